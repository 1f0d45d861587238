"""How much of the ANCF feedforward's error is the inversion's step h?

For the paper's case (0 -> 30 deg in 1 s, dT = 0.36 s fixed so that every grid spans
the same horizon) the inversion is solved at h = 0.02, 0.01 (the default), 0.005 and
0.0025 s, for N = 4 and 10 elements. Printed per step:

* the change of u_ffw from the step before (max over the coarsest grid's points,
  relative to the peak of u_ffw) and the observed order log2 of the ratio of two
  successive changes (Simpson's 4 on a resolved problem);
* the midpoint servo error (``meta['midpoint_servo_error_deg']``);
* the tracking on a plant with the same N: generalized-alpha at a 0.25 ms step and
  at half of it, Richardson-extrapolated (``simulate(extrapolate=True)``), u(t)
  from the samples as ``simulate`` rebuilds it; and that simulation's own error
  estimate (``output_error_estimate``, of the half-step run: the extrapolated one
  is smaller). Tracking figures at or below it are the simulator's floor.

Figures only, no asserts (test_ancf_inversion.py asserts the convergence).

    .venv/bin/python benchmarks/step_refinement.py [--quick]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.simulation import simulate
from stableinv_ros.trajectories import RestToRest

DT = 0.36
SIM_STEP = 2.5e-4


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='N = 4 only, down to h = 5 ms')
    a = ap.parse_args(argv)
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    steps = (0.02, 0.01, 0.005) if a.quick else (0.02, 0.01, 0.005, 0.0025)
    print(f'ANCF arm, 0 -> 30 deg in 1 s, bc approx, dT = {DT} s; tracking on a plant of '
          f'the same N at a {1e3 * SIM_STEP:g} ms step and half of it, extrapolated')
    print(f"{'N':>3} {'h [s]':>7} {'solve [s]':>9} {'du_ffw/peak':>11} {'order':>6} "
          f"{'midpoint [deg]':>14} {'max|z-z_d| [deg]':>16} {'sim error <= [deg]':>18}")
    for N in ((4,) if a.quick else (4, 10)):
        results, u_prev, d_prev = {}, None, None
        for h in steps:
            t0 = time.perf_counter()
            r = solve(Problem(model=AncfManipulator(elements=N), z_d=z_d, pre=DT, post=DT,
                              step=h, bc='approx'))
            t_solve = time.perf_counter() - t0
            results[h] = r
            # u_ffw at the coarsest grid's points (every grid holds them)
            t_c = results[steps[0]].t
            k = np.searchsorted(r.t, t_c - 1e-12)
            if not np.allclose(r.t[k], t_c, atol=1e-9):
                raise RuntimeError(f'h = {h}: the grid does not hold the coarse points')
            u = r.u[k, 0]
            d = None if u_prev is None else np.abs(u - u_prev).max() / np.abs(u).max()
            order = (np.log2(d_prev / d) if d_prev is not None and d > 0 else None)
            sim = simulate(AncfManipulator(elements=N), r.t, r.u, z_d.tf + 2.0,
                           step=SIM_STEP, z_d=z_d, extrapolate=True)
            track = float(np.degrees(np.abs(sim.tracking_error).max()))
            sim_err = float(np.degrees(sim.meta['simulation']['output_error_estimate']))
            print(f"{N:>3} {h:>7g} {t_solve:>9.2f} "
                  f"{'-' if d is None else f'{d:.2e}':>11} "
                  f"{'-' if order is None else f'{order:.1f}':>6} "
                  f"{r.meta['midpoint_servo_error_deg']:>14.1e} {track:>16.2e} "
                  f"{sim_err:>18.1e}", flush=True)
            u_prev, d_prev = u, d
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
