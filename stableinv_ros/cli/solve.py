"""``stableinv solve MODEL``: stable inversion, result to .npz, optional plots."""
from __future__ import annotations

import json
import sys

import numpy as np

from .. import params as P
from ._arm import add_arm_arguments, add_trajectory_arguments, arm_values, trajectory_values
from .progress import Progress

MODELS = {'two-arm': 'two_arm', 'ancf': 'ancf'}
_FLAGS = ('bc', 'pre', 'post', 'step', 'tol', 'max_iter', 'u_max')


def register(sub):
    p = sub.add_parser('solve', help='stable inversion of a model; writes a result .npz',
                       description='Solve the stable-inversion BVP (servo constraints, Simpson '
                                   'finite differences, Newton) and write t, u, q, v, z, z_d, '
                                   'meta to an .npz file.')
    p.add_argument('model', choices=sorted(MODELS), help='two-arm (paper Sec. 3.3) or ancf '
                   '(paper Sec. 4)')
    P.add_cli_arguments(p, _FLAGS)
    add_arm_arguments(p)
    add_trajectory_arguments(p)
    p.add_argument('--out', required=True, help='result file (.npz)')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=run)


def summary(res) -> dict:
    m = res.meta
    zd = m['zero_dynamics']
    return {
        'model': m['model']['name'], 'bc': m['bc'], 'pre_s': m['pre'], 'post_s': m['post'],
        'step_s': m['step'], 'unknowns': m['unknowns'],
        'newton_iterations': m['newton']['iterations'],
        'newton_residuals': m['newton']['residual'],
        'newton_factorisations': m['newton']['factorisations'],
        # Newton's estimate of the error left in u_ffw and q (relative; README "Newton")
        'newton_error_estimate': m['newton'].get('error_estimate'),
        'newton_xtol': m['newton'].get('xtol'),
        'solve_time_s': m['solve_time_s'],
        'slowest_hyperbolic_rate': zd['slowest_hyperbolic_rate'],
        # the rate that set the automatic horizon: the slowest hyperbolic one that is not a
        # lightly damped vibration (README "Horizon")
        'horizon_rate': zd.get('horizon_rate'), 'n_lightly_damped': zd.get('n_lightly_damped'),
        # the slowest hyperbolic pair sets the horizon (two-link: the only pair)
        'lambda_u': zd['lambda_u'], 'lambda_s': zd['lambda_s'],
        'n_stable': zd['n_stable'], 'n_unstable': zd['n_unstable'], 'n_centre': zd['n_centre'],
        'zero_dynamics_resolved': zd.get('resolved', True),
        'midpoint_servo_error_deg': m['midpoint_servo_error_deg'],
        'condition_estimate': m.get('condition_estimate'),
        'max_abs_u': float(np.abs(res.u).max()),
        'max_abs_servo_error_rad': float(np.abs(res.tracking_error).max()),
        'bc_rows': m.get('bc_rows'),
    }


def run(args) -> int:
    from ..inversion.solve import problem_from_params, solve
    from ..results import check_not_input, check_writable

    out = check_writable(args.out)          # before the solve, not after it
    check_not_input(out, '--out', {'--trajectory-file': args.trajectory_file})
    values = {k: getattr(args, k) for k in _FLAGS}
    values.update(arm_values(args, MODELS[args.model]))
    traj, samples = trajectory_values(args)
    values.update(traj)
    prog = Progress(f'solve {args.model}')
    try:
        problem = problem_from_params(values, progress=prog, samples=samples)
        res = solve(problem)
    finally:
        prog.close()
    out = res.save_npz(out)
    s = summary(res)
    if args.json:
        print(json.dumps(s))
    else:
        print(f"{s['model']}: bc={s['bc']}, dT = {s['pre_s']:.3f} s / {s['post_s']:.3f} s, "
              f"h = {s['step_s']:g} s, {s['unknowns']} unknowns")
        if s['zero_dynamics_resolved']:
            print(f"  zero dynamics: {s['n_unstable']} unstable, {s['n_stable']} stable, "
                  f"{s['n_centre']} centre eigenvalues; slowest hyperbolic lambda_u = "
                  f"{s['lambda_u']:.4f} 1/s, lambda_s = {s['lambda_s']:.4f} 1/s")
            if s['n_lightly_damped']:
                print(f"  {s['n_lightly_damped']} of them lightly damped vibrations; the "
                      f"automatic horizon follows the rate {s['horizon_rate']:.4f} 1/s")
        else:
            print('  zero dynamics: not resolved in double precision; not needed by '
                  'bc=approx with pre and post given')
        rows = s['bc_rows'] or {}
        if 'growing_rows_Tf' in rows:
            print(f"  eigenspace rows from the grid's modes: {rows['growing_rows_Tf']} growing "
                  f"fixed at Tf, {rows['rows_T0']} rows at T0 (README \"Boundary conditions "
                  'on the grid")')
        err, xtol = s['newton_error_estimate'], s['newton_xtol']
        floor = err is not None and xtol is not None and err > xtol
        print(f"  Newton: {s['newton_iterations']} iterations "
              f"({s['newton_factorisations']} factorisations), residuals "
              + ' '.join(f'{r:.1e}' for r in s['newton_residuals'])
              + ('' if err is None else f"; error estimate {err:.1e}")
              + (f" (above xtol {xtol:.0e}: the round-off floor of this system, u_ffw is "
                 "settled only to about that)" if floor else '')
              + f"; {s['solve_time_s']:.3f} s")
        cond = s['condition_estimate']
        print(f"  max|u_ffw| = {s['max_abs_u']:.5g}; servo error at midpoints "
              f"{s['midpoint_servo_error_deg']:.2e} deg; condition estimate "
              + (f'{cond:.1e}' if cond else 'n/a') + f"; wrote {out}")
    if args.plot:
        for path in make_plots(res, problem.model, args.plot):
            print(f'  plot {path}', file=sys.stderr)
    return 0


def make_plots(res, model, out_dir):
    if model.joints_are_coordinates:   # the two-link arm: its own figures
        from ..inversion.verify import forward_check
        from ..plots.two_arm import solution_figures
        return solution_figures(res, model, out_dir, z_sim=forward_check(model, res))
    from ..plots.ancf_inversion import inversion_figures
    return inversion_figures(res, model, out_dir)
