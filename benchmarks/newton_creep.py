"""The evidence for Newton's creep test (README "Hopeless requests"), over a sweep.

    .venv/bin/python benchmarks/newton_creep.py [--jobs 2] [--quick]

Solves 216 requests on the ANCF arm (N = 2, 4, 6; E = 3e5, 1e6, 1.2e7 Pa; 30, 60, 90,
150 deg in 0.3, 0.5, 1 s; both kinds of boundary conditions; guess 'auto', so every
initial guess an attempt makes is a Newton run of its own) with the creep test
switched off (CREEP_WINDOW = infinity), records every Newton run (its damping factors
and how it ended), and prints for thresholds 2^-6 ... 2^-10 the longest run of steps
damped that far among the runs that converged, and how many runs that used all of
max_iter had CREEP_WINDOW of them in a row, with the iterations the test saves. Then
the wall time of each request (with the test off), so the sweep doubles as a list of
the slow failures. --quick: N = 2 only (72 requests, a few minutes). Figures only, no
asserts. The full sweep takes about 30 min with two jobs on the 2-core machine.
"""
from __future__ import annotations

import argparse
import itertools
import multiprocessing
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def requests(quick: bool):
    elements = (2,) if quick else (2, 4, 6)
    return list(itertools.product(elements, (30, 60, 90, 150), (0.3, 0.5, 1.0),
                                  (1.2e7, 1e6, 3e5), ('approx', 'original')))


def run_request(case):
    """One request with the creep test off: (case, seconds, outcome, Newton runs)."""
    from stableinv_ros.errors import StableInvError
    from stableinv_ros.inversion import newton as newton_module
    from stableinv_ros.inversion import solve as solve_module
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest

    newton_module.CREEP_WINDOW = 10 ** 9
    runs = []
    original = solve_module.newton

    def recording(*args, **kwargs):
        try:
            out = original(*args, **kwargs)
        except StableInvError as exc:
            rep = getattr(exc, 'report', None)
            if rep is not None:
                runs.append((False, rep.reason or 'iterations', list(rep.damping)))
            raise
        runs.append((True, 'converged', list(out[1].damping)))
        return out

    solve_module.newton = recording
    N, angle, duration, E, bc = case
    problem = solve_module.Problem(model=AncfManipulator(elements=N).replace(E=E),
                                   z_d=RestToRest.from_degrees(0.0, angle, duration), bc=bc)
    t = time.perf_counter()
    try:
        solve_module.solve(problem)
        outcome = 'converged'
    except StableInvError as exc:
        outcome = type(exc).__name__
    return case, time.perf_counter() - t, outcome, runs


def longest_run(damping, limit) -> int:
    best = cur = 0
    for a in damping:
        cur = cur + 1 if a <= limit else 0
        best = max(best, cur)
    return best


def first_window(damping, limit, window):
    """Iteration at which ``window`` steps in a row damped to <= limit are complete."""
    cur = 0
    for i, a in enumerate(damping):
        cur = cur + 1 if a <= limit else 0
        if cur >= window:
            return i + 1
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--quick', action='store_true', help='N = 2 only')
    args = ap.parse_args()
    from stableinv_ros.inversion.newton import CREEP_DAMPING, CREEP_WINDOW

    cases = requests(args.quick)
    with multiprocessing.get_context('spawn').Pool(args.jobs) as pool:
        results = list(pool.imap_unordered(run_request, cases))
    runs = [r for _, _, _, rs in results for r in rs]
    ok = [d for good, _, d in runs if good]
    full = [d for good, reason, d in runs if not good and reason == 'iterations']
    print(f'{len(cases)} requests, {len(runs)} Newton runs: {len(ok)} converged, '
          f'{len(full)} used all of max_iter (creep test off)')
    print(f'current test: {CREEP_WINDOW} steps in a row damped to <= {CREEP_DAMPING:.3g}')
    print('damping limit | longest run, converged | max_iter runs with a window of W '
          '(iterations saved / spent)')
    for k in (6, 8, 10):
        limit = 2.0 ** -k
        cols = []
        for window in (6, CREEP_WINDOW, 10):
            hits = [(len(d), first_window(d, limit, window)) for d in full]
            saved = sum(n - h for n, h in hits if h)
            cols.append(f'W = {window}: {sum(1 for _, h in hits if h)} '
                        f'({saved} / {sum(n for n, _ in hits)})')
        print(f'  2^-{k:<2d}        | {max((longest_run(d, limit) for d in ok), default=0):3d} '
              f'| ' + '; '.join(cols))
    print('\nrequests (creep test off): N, deg, s, E, bc, wall s, outcome')
    for case, wall, outcome, _ in sorted(results):
        print(f'  {case[0]} {case[1]:4d} {case[2]:4.1f} {case[3]:8.0e} {case[4]:8s} '
              f'{wall:6.1f}  {outcome}')
    fails = [wall for _, wall, outcome, _ in results if outcome != 'converged']
    print(f'{len(fails)} requests fail, {sum(fails):.0f} s in all')


if __name__ == '__main__':
    main()
