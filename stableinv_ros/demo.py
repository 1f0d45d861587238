"""The main job (``make demo``).

1. Offline, the paper's case (Sec. 4.2): invert the ANCF arm with 4 elements,
   simulate the feedforward on 10 elements, compare with the rigid input, print the
   tracking errors and write the figures; then beyond the paper: invert with 10
   elements, simulate on 10 and on 20. The two-link benchmark (Sec. 3.3) runs first.
2. Through ROS 2: start solver, plant, player and recorder as separate processes on
   localhost, ask the solver for the default ANCF feedforward through its service,
   stream it into the plant, record the run to out/demo_run.mcap, print the report
   of the recording; an incomplete run ends the demo with exit code 8.
   (``bags/demo_run.mcap``, the shipped example, is re-recorded only by
   ``make example-bag``.)

    python -m stableinv_ros.demo [--out DIR] [--offline-only] [--bag FILE]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def two_arm_part(out: Path):
    from .inversion.solve import Problem, solve
    from .inversion.verify import forward_check
    from .models.two_arm import TwoArm
    from .plots.two_arm import solution_figures
    from .results import output_error
    from .trajectories import RestToRest

    model = TwoArm()
    res = solve(Problem(model, RestToRest.from_degrees(0.0, 30.0, 1.0), pre=0.5, post=0.5,
                        step=0.01, bc='original'))
    z = forward_check(model, res)
    ev = res.meta['zero_dynamics']['eigenvalues_real']
    print(f'two-link arm (paper Sec. 3.3): lambda_u = {max(ev):.4f} 1/s, lambda_s = '
          f'{min(ev):.4f} 1/s; max|beta| = {np.degrees(np.abs(res.q[:, 1]).max()):.3f} deg; '
          f'max|u_ffw| = {np.abs(res.u).max():.4f} N m; forward-simulated max|z - z_d| = '
          f'{np.degrees(np.abs(output_error(z, res.z_d)).max()):.1e} deg; '
          f"{res.meta['newton']['iterations']} Newton iterations, "
          f"{1e3 * res.meta['solve_time_s']:.0f} ms")
    return solution_figures(res, model, out / 'two_arm', z_sim=z)


def ancf_part(out: Path):
    from .inversion.evaluate import simulate_feedforward, simulate_rigid
    from .inversion.solve import Problem, solve
    from .models.ancf.manipulator import AncfManipulator
    from .plots.ancf_inversion import comparison_figures
    from .trajectories import RestToRest

    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    plant10 = AncfManipulator(elements=10)
    rows, paths = [], []
    res4 = None
    for n_inv, plants in ((4, (10,)), (10, (10, 20))):
        t = time.perf_counter()
        res = solve(Problem(AncfManipulator(elements=n_inv), z_d, step=0.01))
        t_solve = time.perf_counter() - t
        for n_plant in plants:
            plant = plant10 if n_plant == 10 else AncfManipulator(elements=n_plant)
            variants = [('simpson', False)]
            if (n_inv, n_plant) == (4, 10):
                variants += [('linear', True), ('zoh', True)]
            for interp, nodes in variants:
                sim, trk = simulate_feedforward(res, plant, interpolation=interp,
                                                nodes_only=nodes)
                how = f'{interp}, ' + ('nodes 100 Hz' if nodes else 'all 200 Hz')
                rows.append((f'u_ffw (N = {n_inv})', n_plant, how, trk, t_solve))
                if (n_inv, n_plant, interp) == (4, 10, 'simpson'):
                    sim4 = sim
        if n_inv == 4:
            res4 = res
    # the eigenspace conditions, rows from the grid's modes (README "Boundary conditions
    # on the grid"): the same tracking, and u_ffw independent of the horizon
    t = time.perf_counter()
    orig = solve(Problem(AncfManipulator(elements=4), z_d, step=0.01, bc='original'))
    t_orig = time.perf_counter() - t
    _, otrk = simulate_feedforward(orig, plant10)
    # after the three N = 4 rows
    rows.insert(3, ('u_ffw (N=4,orig)', 10, 'simpson, all 200 Hz', otrk, t_orig))
    rig, rtrk = simulate_rigid(z_d, plant10, t_start=res4.t[0])
    rows.append(('u_rigid = z_d\'', 10, 'linear, 1 kHz', rtrk, 0.0))
    print('ANCF arm (paper Sec. 4.2): 0 -> 30 deg in 1 s, h = 0.01 s, approximated BCs '
          f"(orig: the eigenspace BCs), automatic dT = {res4.meta['pre']:.2f} s")
    print(f"  {'input':<16s} {'plant N':>7s} {'u(t) between samples':>22s} "
          f"{'max|z-z_d| [deg]':>17s} {'after tf [deg]':>15s} {'solve [s]':>10s}")
    for name, n_plant, interp, trk, ts in rows:
        print(f'  {name:<16s} {n_plant:>7d} {interp:>22s} {trk.max_abs_error_deg:>17.4f} '
              f'{trk.residual_oscillation_deg:>15.4f} {ts:>10.2f}')
    label = (f'inverted with N = 4, simulated with N = 10\nmax|e| = '
             f'{rows[0][3].max_abs_error_deg:.3f} deg (rigid input: '
             f'{rtrk.max_abs_error_deg:.2f} deg)')
    paths += comparison_figures(res4, sim4, rig, out / 'ancf', z_d, label)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='stableinv_ros.demo', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default='out/demo', help='folder for the figures')
    ap.add_argument('--bag', default='out/demo_run.mcap', help='MCAP file of the ROS run')
    ap.add_argument('--offline-only', action='store_true', help='skip the ROS 2 part')
    args = ap.parse_args(argv)
    out = Path(args.out)
    paths = two_arm_part(out)
    paths += ancf_part(out)
    print('figures: ' + ', '.join(str(p) for p in paths))
    if args.offline_only:
        return 0
    from .errors import IncompleteRunError, StableInvError
    from .pipeline import run_pipeline

    print('ROS 2 run: solver_node, plant_node, player_node, recorder_node as processes')
    try:
        rep = run_pipeline(output=args.bag)
    except StableInvError as exc:
        print(f'demo: ROS run failed: {exc}', file=sys.stderr)
        return exc.exit_code
    if not rep['complete']:      # no plots of a broken run (they were drawn before this)
        print('demo: the ROS run is incomplete: ' + '; '.join(rep['incomplete_reasons']),
              file=sys.stderr)
        return IncompleteRunError.exit_code
    from .plots.run import plot_run
    from .recording.analysis import run_data

    for path in plot_run(run_data(rep['output']), out / 'ros_run'):
        print(f'figure: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
