"""Benchmark of the stable inversion of the ANCF arm (paper Sec. 4): time and memory.

    .venv/bin/python benchmarks/invert_ancf.py [--repeat 1] [--quick]

Every case runs in a fresh subprocess, so its peak resident memory (ru_maxrss) is its
own; the import-only baseline of such a subprocess is printed for comparison.

1. Default settings (bc='approx', automatic dT, h = 0.01 s, 0 -> 30 deg in 1 s) for
   N = 4 and N = 10: wall time of ``solve`` (initial guess included), Newton
   iterations and factorisations, unknowns, LU fill, ru_maxrss; tracemalloc peak
   (Python-level allocations, numpy arrays included; SuperLU's own memory is not
   seen by tracemalloc) in a second subprocess, because tracing slows the run.
2. Horizon: N = 4, dT = pre = post = 0.25, 0.5, 1, 2 s: time per grid point.
3. Mesh: N = 2, 4, 6, 8, 10 at dT = 0.36 s: time vs unknowns, fitted exponent.

Figures only, no asserts. Wall times are best of --repeat subprocess runs.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


# -- one case, in the child process ----------------------------------------------------
def run_case(elements: int, dT: float, trace: bool) -> dict:
    import resource
    import time
    import tracemalloc

    sys.path.insert(0, str(ROOT))
    import numpy as np

    from stableinv_ros.inversion.solve import Problem, solve
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    problem = Problem(model=AncfManipulator(elements=elements),
                      z_d=RestToRest.from_degrees(0.0, 30.0, 1.0),
                      pre=dT, post=dT, step=0.01, bc='approx')
    if trace:
        tracemalloc.start()
    t = time.perf_counter()
    res = solve(problem)
    wall = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1] if trace else None
    if trace:
        tracemalloc.stop()
    m, nw = res.meta, res.meta['newton']
    return {'elements': elements, 'pre': m['pre'], 'points': int(res.t.size),
            'unknowns': m['unknowns'], 'lu_nnz': m['lu_nnz'], 'wall_s': wall,
            'setup_s': m.get('setup_time_s'), 'newton_s': nw['time_s'],
            'factor_s': nw['factor_time_s'], 'iterations': nw['iterations'],
            'factorisations': nw['factorisations'], 'residual': nw['residual'][-1],
            'max_abs_u': float(np.abs(res.u).max()),
            'attempts': m.get('attempts'), 'tracemalloc_peak_mib': None if peak is None
            else peak / 2 ** 20, 'rss_before_mib': rss0 / 1024,
            'rss_peak_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def baseline() -> dict:
    import resource

    sys.path.insert(0, str(ROOT))
    import stableinv_ros.inversion.solve  # noqa: F401
    import stableinv_ros.models.ancf.manipulator  # noqa: F401
    return {'rss_peak_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


# -- the driver -----------------------------------------------------------------------
def child(args: list) -> dict:
    out = subprocess.run([sys.executable, __file__, '--child', json.dumps(args)],
                         capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, 'PYTHONPATH': str(ROOT)})
    if out.returncode != 0:
        raise RuntimeError(f'case {args} failed:\n{out.stderr[-2000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def best(args: list, repeat: int) -> dict:
    runs = [child(args) for _ in range(repeat)]
    r = min(runs, key=lambda c: c['wall_s'])
    r['rss_peak_mib'] = max(c['rss_peak_mib'] for c in runs)
    return r


def note_attempts(r):
    """solve() retries other initial guesses when the rigid motion fails: say so."""
    if r.get('attempts') and len(r['attempts']) > 1:
        print(f"    N = {r['elements']}, dT = {r['pre']:.2f}: attempts {r['attempts']}")


def fit_exponent(x, y) -> float:
    import numpy as np
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=1, help='subprocess runs per case (best)')
    ap.add_argument('--quick', action='store_true', help='fewer cases (a smoke run)')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child is not None:
        spec = json.loads(a.child)
        print(json.dumps(baseline() if spec == 'baseline' else run_case(*spec)))
        return 0

    import platform

    print(f'stable inversion of the ANCF arm; python {platform.python_version()}, '
          f'{os.cpu_count()} CPUs; best of {a.repeat}; each case a fresh subprocess')
    base = child('baseline')
    print(f"import-only subprocess: ru_maxrss {base['rss_peak_mib']:.0f} MiB\n")

    print('1. default settings: bc=approx, automatic dT, h = 0.01 s')
    hdr = (f"{'N':>3} {'dT s':>5} {'unknowns':>9} {'LU nnz':>10} {'it':>3} {'fact':>4} "
           f"{'wall s':>7} {'newton s':>8} {'LU s':>6} {'rss MiB':>8} {'tracemalloc MiB':>16}")
    print(hdr)
    for N in ((4,) if a.quick else (4, 10)):
        r = best([N, -1.0, False], a.repeat)
        tm = child([N, -1.0, True])
        print(f"{N:>3} {r['pre']:>5.2f} {r['unknowns']:>9} {r['lu_nnz']:>10} "
              f"{r['iterations']:>3} {r['factorisations']:>4} {r['wall_s']:>7.2f} "
              f"{r['newton_s']:>8.2f} {r['factor_s']:>6.2f} {r['rss_peak_mib']:>8.0f} "
              f"{tm['tracemalloc_peak_mib']:>16.0f}")
        note_attempts(r)

    print('\n2. horizon: N = 4, pre = post = dT')
    print(f"{'dT s':>5} {'points':>7} {'unknowns':>9} {'it':>3} {'fact':>4} {'wall s':>7} "
          f"{'ms/point':>9} {'LU us/pt/fact':>13} {'rss MiB':>8}")
    pts, walls, lus = [], [], []
    for dT in ((0.25, 1.0) if a.quick else (0.25, 0.5, 1.0, 2.0)):
        r = best([4, dT, False], a.repeat)
        pts.append(r['points'])
        walls.append(r['wall_s'])
        lus.append(r['factor_s'] / r['factorisations'])
        print(f"{dT:>5.2f} {r['points']:>7} {r['unknowns']:>9} {r['iterations']:>3} "
              f"{r['factorisations']:>4} {r['wall_s']:>7.2f} "
              f"{1e3 * r['wall_s'] / r['points']:>9.3f} "
              f"{1e6 * lus[-1] / r['points']:>13.0f} {r['rss_peak_mib']:>8.0f}")
        note_attempts(r)
    print(f'   fitted exponents: wall ~ points^{fit_exponent(pts, walls):.2f}, one LU ~ '
          f'points^{fit_exponent(pts, lus):.2f} (wall also follows the number of '
          'factorisations: chord steps reuse the LU)')

    print('\n3. mesh: dT = 0.36 s (the N = 4 automatic value)')
    print(f"{'N':>3} {'unknowns':>9} {'LU nnz':>10} {'it':>3} {'fact':>4} {'wall s':>7} "
          f"{'newton s':>8} {'one LU s':>8} {'us/unknown':>10} {'rss MiB':>8}")
    unk, walls, newt, lus, nnz = [], [], [], [], []
    for N in ((2, 6) if a.quick else (2, 4, 6, 8, 10)):
        r = best([N, 0.36, False], a.repeat)
        unk.append(r['unknowns'])
        walls.append(r['wall_s'])
        newt.append(r['newton_s'])
        lus.append(r['factor_s'] / r['factorisations'])
        nnz.append(r['lu_nnz'])
        print(f"{N:>3} {r['unknowns']:>9} {r['lu_nnz']:>10} {r['iterations']:>3} "
              f"{r['factorisations']:>4} {r['wall_s']:>7.2f} {r['newton_s']:>8.2f} "
              f"{lus[-1]:>8.3f} "
              f"{1e6 * r['wall_s'] / r['unknowns']:>10.1f} {r['rss_peak_mib']:>8.0f}")
        note_attempts(r)
    print(f'   fitted exponents: wall ~ unknowns^{fit_exponent(unk, walls):.2f}, '
          f'Newton ~ unknowns^{fit_exponent(unk, newt):.2f}, one LU ~ '
          f'unknowns^{fit_exponent(unk, lus):.2f}, LU nnz ~ unknowns^{fit_exponent(unk, nnz):.2f}'
          ' (the time-ordered band is ~nx wide: fill ~ points nx^2)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
