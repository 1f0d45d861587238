"""Two-link benchmark: wall time of the h = 0.01 s, dT = 0.5 s stable inversion (from
the DAE alone) next to scipy's solve_bvp on the hand-derived explicit internal
dynamics, at equal accuracy, measured in the same run.

Accuracy = max |beta - beta_ref| over [T0, Tf] against a fine solve_bvp reference
(tol 1e-10). For solve_bvp the loosest tolerance that reaches our accuracy is
chosen from a sweep (``TOLERANCES``), on a start mesh of 201 nodes (the nodes of our
h = 0.01 s grid). Times are the median of repeated runs.

    .venv/bin/python benchmarks/two_arm.py
"""
import statistics
import time

import numpy as np

from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.reference.two_arm_internal import TwoArmInternalDynamics
from stableinv_ros.trajectories import RestToRest


#: solve_bvp tolerances of the sweep, loosest first. It starts at 1e-2: on the 201-node
#: start mesh (our grid's nodes) tol 1e-3 already reaches our h = 0.01 s accuracy
#: (until 2026-12-17 the sweep began at 1e-4, which made solve_bvp look 2x slower than
#: it is at equal accuracy)
TOLERANCES = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)


#: errors within this fraction of ours count as equal in the second comparison
EQUAL_WITHIN = 0.01
#: rounds of the alternating timing of the equal-accuracy pair
ALTERNATE = 30


def alternating(a, b, rounds=ALTERNATE):
    """Medians of a() and b() timed in turn (the same load on both)."""
    ta, tb = [], []
    for _ in range(rounds):
        for fn, out in ((a, ta), (b, tb)):
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    return statistics.median(ta), statistics.median(tb)


def timed(fn, repeats=7):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main():
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    ref = TwoArmInternalDynamics(z_d)
    fine = ref.solve(-0.5, 1.5, tol=1e-10, nodes=2001, max_nodes=10**6)
    tt = np.linspace(-0.5, 1.5, 4001)

    def ours():
        return solve(Problem(TwoArm(), z_d, pre=0.5, post=0.5, step=0.01, bc='original'))

    solve(Problem(TwoArm(), z_d, pre=0.5, post=0.5, step=0.01, bc='original'))  # warm-up
    t_ours, res = timed(ours)
    beta_ref = fine.sol(res.t)[0]
    err_ours = np.abs(res.q[:, 1] - beta_ref).max()
    _, _, u_ref = ref.evaluate(fine, res.t)
    err_u = np.abs(res.u[:, 0] - u_ref).max()
    t_approx, _ = timed(lambda: solve(Problem(TwoArm(), z_d, pre=0.5, post=0.5, step=0.01,
                                              bc='approx')))
    print('two-link stable inversion, 0 -> 30 deg in 1 s, dT = 0.5 s, h = 0.01 s')
    print(f'  stableinv (DAE, original BCs): {1e3 * t_ours:7.2f} ms   max|dbeta| = '
          f'{err_ours:.2e} rad, max|du| = {err_u:.2e} N m, '
          f"{res.meta['newton']['iterations']} Newton iterations")
    print(f'  stableinv (DAE, approx BCs):   {1e3 * t_approx:7.2f} ms')
    rows = []
    for tol in TOLERANCES:
        t_b, sol = timed(lambda: ref.solve(-0.5, 1.5, tol=tol, nodes=201), repeats=5)
        err = np.abs(sol.sol(tt)[0] - fine.sol(tt)[0]).max()
        rows.append((tol, t_b, err))
        print(f'  solve_bvp tol {tol:.0e}:           {1e3 * t_b:7.2f} ms   max|dbeta| = {err:.2e} rad')
    # equal accuracy: at most ours; and within EQUAL_WITHIN of ours, where the strict
    # rule would turn on the third digit of the error
    for label, bound in (('at most ours', err_ours),
                         (f'within {EQUAL_WITHIN:.0%} of ours', (1 + EQUAL_WITHIN) * err_ours)):
        equal = [r for r in rows if r[2] <= bound]
        if not equal:
            print(f'equal accuracy ({label}): no solve_bvp tolerance in the sweep reaches '
                  f'it; tightest: {rows[-1][2]:.2e} rad')
            continue
        tol = equal[0][0]
        t_a, t_b = alternating(ours, lambda: ref.solve(-0.5, 1.5, tol=tol, nodes=201))
        print(f'equal accuracy ({label}): solve_bvp tol {tol:.0e} ({equal[0][2]:.2e} rad); '
              f'timed alternately, {ALTERNATE} rounds, medians: stableinv {1e3 * t_a:.2f} ms, '
              f'solve_bvp {1e3 * t_b:.2f} ms: stableinv is {t_b / t_a:.2f}x the speed of '
              'solve_bvp')
    # the other way round: for each solve_bvp tolerance, our cheapest step that is as
    # accurate (Simpson is fourth order: the error falls ~16x per halving of h)
    ours_rows = []
    for h in (0.02, 0.01, 0.005, 0.0025, 0.00125, 0.000625, 0.0003125):
        t_h, r = timed(lambda: solve(Problem(TwoArm(), z_d, pre=0.5, post=0.5, step=h,
                                             bc='original', tol=1e-12)), repeats=3)
        ours_rows.append((h, t_h, np.abs(r.q[:, 1] - fine.sol(r.t)[0]).max()))
        print(f'  stableinv h = {h:<9g}          {1e3 * t_h:7.2f} ms   max|dbeta| = '
              f'{ours_rows[-1][2]:.2e} rad')
    for tol, t_b, err in rows:
        ok = [o for o in ours_rows if o[2] <= err]
        if ok:
            h, t_h, e = min(ok, key=lambda o: o[1])
            print(f'  at the accuracy of solve_bvp tol {tol:.0e} ({err:.1e} rad): stableinv '
                  f'h = {h:g} in {1e3 * t_h:.2f} ms vs {1e3 * t_b:.2f} ms: ratio {t_b / t_h:.2f}')
        else:
            print(f'  at the accuracy of solve_bvp tol {tol:.0e} ({err:.1e} rad): no step of '
                  f'the sweep reaches it')
    print(f'  for scale (issue text, not measured here): CasADi + IPOPT index-1 '
          f'Hermite-Simpson about 14 ms -> ratio {0.014 / t_ours:.2f}')


if __name__ == '__main__':
    main()
