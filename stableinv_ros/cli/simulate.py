"""``stableinv simulate ancf``: forward simulation with a rigid or a solver input."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ._arm import (TRAJECTORY_FLAGS, add_arm_arguments, add_trajectory_arguments, arm_values,
                   refuse_given, trajectory_values)
from .progress import Progress

MODELS = {'ancf': 'ancf', 'two-arm': 'two_arm'}


def register(sub):
    p = sub.add_parser('simulate', help='forward simulation of a feedforward input',
                       description='Simulate the manipulator (generalized-alpha, index 3) '
                                   'driven by the rigid-beam input u = dz_d/dt or by the input '
                                   'of a solver result (.npz), from its first time T0 at the '
                                   'equilibrium of z_d(T0); after the last sample u = 0 (velocity '
                                   'input) or the last sample held (torque input).')
    p.add_argument('model', choices=sorted(MODELS), help='ancf (paper Sec. 4) or two-arm')
    add_arm_arguments(p, elements_default=10, elements_help='number of ANCF elements of the simulated arm (the plant)')
    p.add_argument('--input', required=True, metavar='rigid|FILE.npz',
                   help="'rigid' (inverse of the equivalent rigid beam, ANCF only) or a solver "
                        'result file')
    add_trajectory_arguments(p)
    p.add_argument('--t-end', type=float, default=None, dest='t_end',
                   help='end time [s] (default: tf + 2 s)')
    p.add_argument('--interpolation', choices=('simpson', 'linear', 'zoh'), default='simpson',
                   help='how u is rebuilt from the samples (default simpson)')
    p.add_argument('--step', type=float, default=None,
                   help='integrator step [s] (default 5 ms for ancf, 1 ms for two-arm)')
    p.add_argument('--rho-inf', type=float, default=0.9, dest='rho_inf',
                   help='generalized-alpha spectral radius at infinity in [0, 1] (default 0.9)')
    p.add_argument('--extrapolate', action='store_true',
                   help='also integrate with step/2 and return the Richardson extrapolation '
                        '(third order; about 1.5x the speed at equal accuracy, README '
                        '"Forward simulation"), with an error estimate')
    p.add_argument('--out', required=True, help='simulation result file (.npz)')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--gif', action='store_true', help='with --plot: also an animated GIF')
    p.set_defaults(func=run)


def _model(args):
    """The plant: its own physical parameters, set independently of the solver's."""
    from ..models.factory import make_model
    return make_model(arm_values(args, MODELS[args.model]))


def _input(args, model):
    """(t_u, u, z_d, tf, source description, trajectory metadata)."""
    from ..inversion.solve import trajectory_from_params
    from ..results import Result

    if args.input == 'rigid':
        if model.input_kind != 'velocity':
            raise ParameterError("input 'rigid' is the rigid-beam inverse u = dz_d/dt of a "
                                 'velocity-driven arm (ancf); give a solver result file for '
                                 'two-arm')
        from ..models.rigid_beam import RigidBeamInverse
        vals, samples = trajectory_values(args)
        tr = trajectory_from_params(vals, samples)
        t_u, u = RigidBeamInverse(tr).samples()
        return t_u, u, tr, tr.tf, 'rigid', tr.describe()
    refuse_given(args, TRAJECTORY_FLAGS, "the desired output of --input FILE is the result's "
                 "own; these flags are for --input rigid")
    path = Path(args.input)
    if path.suffix != '.npz':
        raise ParameterError(f"input must be 'rigid' or a .npz result file, got {args.input!r}")
    res = Result.load_npz(path)
    if res.u.shape[1] != model.m:
        raise ParameterError(f'{path}: u has {res.u.shape[1]} columns, model has m = {model.m}')
    kind = res.meta.get('model', {}).get('input_kind') if isinstance(res.meta.get('model'),
                                                                        dict) else None
    if kind and kind != model.input_kind:
        raise ParameterError(f'{path}: input kind {kind!r} does not fit the {model.name} model '
                             f'({model.input_kind!r})')
    traj = res.meta.get('trajectory') if isinstance(res.meta.get('trajectory'), dict) else {}
    tf = float(res.t[-1]) if traj.get('tf') is None else float(traj['tf'])
    return res.t, res.u, (res.t, res.z_d), tf, str(path), {**traj, 'tf': tf}


def summary(res, tf):
    """Max |z - z_d| and residual oscillation after tf, both in degrees; the latter
    None where the run ends before tf has passed (t_end <= tf: nothing to measure)."""
    e = np.degrees(res.tracking_error[:, 0])
    after = res.t >= tf
    if res.t[-1] <= tf:
        residual = half = None
    else:
        z_after = np.degrees(np.unwrap(res.z[after, 0]))
        residual = float(np.abs(e[after]).max())
        half = float(0.5 * (z_after.max() - z_after.min()))
    return {'max_abs_error_deg': float(np.abs(e).max()),
            'residual_amplitude_deg': residual, 'residual_half_peak_to_peak_deg': half}


def run(args) -> int:
    from ..results import check_not_input, check_writable
    from ..simulation import simulate
    from ..simulation.integrator import MIN_STEP

    out = check_writable(args.out)          # before the simulation, not after it
    if args.gif and not args.plot:
        raise ParameterError('--gif is written into the --plot folder: give --plot DIR too')
    check_not_input(out, '--out', {'--input': args.input if args.input != 'rigid' else None,
                                   '--trajectory-file': getattr(args, 'trajectory_file', None)})
    model = _model(args)
    t_u, u, z_d, tf, source, traj = _input(args, model)
    t_end = tf + 2.0 if args.t_end is None else float(args.t_end)
    if not (np.isfinite(t_end) and t_end > t_u[0]):
        raise ParameterError(f't_end must be > the first input time {t_u[0]:g} s, '
                             f'got {args.t_end!r}')
    if args.step is not None and not (np.isfinite(args.step) and MIN_STEP <= args.step <= 0.1):
        # one range for the flag (the Simulator's own is [MIN_STEP, 1] s)
        raise ParameterError(f'--step must be in [{MIN_STEP:g}, 0.1] s, got {args.step!r}')
    if not 0.0 <= args.rho_inf <= 1.0:
        raise ParameterError(f'rho_inf must be in [0, 1], got {args.rho_inf!r}')
    progress = Progress(f'simulate {model.name}')
    try:
        res = simulate(model, t_u, u, t_end, interpolation=args.interpolation,
                       step=args.step, z_d=z_d, rho_inf=args.rho_inf,
                       extrapolate=args.extrapolate, progress=progress)
    finally:
        progress.close()
    res.meta['input_source'] = source
    res.meta['trajectory'] = traj
    from ..models.factory import params_of
    from ..results import Result
    res.meta['plant_params'] = params_of(model)
    if source != 'rigid':
        # the inverse model the input was computed for, beside the plant's own
        res.meta['inverse_model_params'] = Result.load_npz(source).meta.get('params')
    s = summary(res, tf)
    res.meta['summary'] = s
    out = res.save_npz(out)
    sim = res.meta['simulation']
    print(f'{model.name}: input {source} ({sim["interpolation"]}), t = {res.t[0]:g} .. '
          f'{res.t[-1]:g} s, step {sim["step"]:.4g} s, rho_inf {sim["rho_inf"]:g}')
    print(f'  max |z - z_d| = {s["max_abs_error_deg"]:.4f} deg')
    if sim['extrapolate']:
        print(f'  Richardson-extrapolated (step {sim["step"]:.4g} s and half of it); the '
              f'half-step run is within about '
              f'{np.degrees(sim["output_error_estimate"]):.2g} deg of the exact solution')
    if s['residual_amplitude_deg'] is None:
        print(f'  residual oscillation after tf = {tf:g} s: not measured, the run ends at '
              f't_end = {res.t[-1]:g} s')
    else:
        print(f'  residual oscillation after tf = {tf:g} s: {s["residual_amplitude_deg"]:.4f} '
              f'deg (max |z - z_d|), {s["residual_half_peak_to_peak_deg"]:.4f} deg (half '
              'peak-to-peak)')
    print(f'  wall time {sim["wall_time_s"]:.3f} s (real-time factor '
          f'{sim["real_time_factor"]:.1f}), wrote {out}')
    if args.plot:
        from ..plots.ancf import plot_simulation
        for path in plot_simulation(res, model, args.plot, tf=tf, gif=args.gif):
            print(f'  plot {path}', file=sys.stderr)
    return 0
