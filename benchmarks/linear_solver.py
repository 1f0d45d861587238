"""Benchmark of the linear solvers of the Simpson BVP: structured ABD factor vs SuperLU.

    .venv/bin/python benchmarks/linear_solver.py [--big] [--quick]

One factorisation of the row-scaled Jacobian at the rigid-motion guess of the ANCF arm
(bc='approx', h = 0.01 s, 0 -> 30 deg in 1 s), built directly from the Discretisation
(no zero dynamics, so meshes that ``solve`` cannot prepare are measured too). Every
(case, solver) runs in a fresh subprocess: its ru_maxrss is its own (the import-only
baseline is printed). Structured: the first factorisation of a solve includes the
destination map of the sparse pattern (cached afterwards); 'steady' is the best of the
following ones, as Newton sees them. SuperLU: best of two. Ratios are SuperLU /
structured. With --big also N = 40.

1. Mesh: N = 2, 4, 6, 8, 10, 20 (40) at dT = 0.36 s: exponents vs nx and vs unknowns.
2. Horizon: N = 4, dT = 0.25, 0.5, 1, 2 s: exponents vs points.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_case(elements: int, dT: float, solver: str, compare: bool, repeat: int) -> dict:
    import resource
    import time

    sys.path.insert(0, str(ROOT))
    import numpy as np

    from stableinv_ros.inversion import structured
    from stableinv_ros.inversion.collocation import Discretisation, SimpsonGrid
    from stableinv_ros.inversion.inverse_model import InverseModel
    from stableinv_ros.inversion.newton import _factor, _row_max, _row_scaled
    from stableinv_ros.inversion.solve import build_boundary_conditions
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    inv = InverseModel(AncfManipulator(elements=elements), z_d, 'position')
    h = 0.01
    K = int(round((1.0 + 2 * dT) / h))
    grid = SimpsonGrid(-dT, 1.0 + dT, K)
    bc = build_boundary_conditions(inv, None, 'approx', grid.T0, grid.Tf)
    disc = Discretisation(inv, grid, bc)
    X = inv.rigid_guess(grid.t).ravel()
    J = disc.jacobian(X)
    D = 1.0 / _row_max(J)                     # Newton's row scaling
    b = np.random.default_rng(0).normal(size=disc.size)
    out = {'elements': elements, 'dT': dT, 'points': grid.npts, 'nx': inv.nx,
           'unknowns': disc.size, 'solver': solver}
    if solver == 'structured':
        st = disc.block_structure()
        t = time.perf_counter()
        lu = structured.factor(J, D, st)
        out['first_s'] = time.perf_counter() - t
        steady = []
        for _ in range(repeat):
            del lu
            t = time.perf_counter()
            lu = structured.factor(J, D, st)
            steady.append(time.perf_counter() - t)
        out['factor_s'] = min(steady)
        out['growth'] = lu.growth
    else:
        times = []
        for _ in range(max(repeat, 1)):
            t = time.perf_counter()
            lu = _factor(_row_scaled(J, D))
            times.append(time.perf_counter() - t)
            if len(times) < max(repeat, 1):
                del lu
        out['factor_s'] = out['first_s'] = min(times)
    t = time.perf_counter()
    x = lu.solve(b)
    out['solve_s'] = time.perf_counter() - t
    out['nnz'] = int(lu.nnz) if solver == 'structured' else int(lu.L.nnz + lu.U.nnz)
    if compare:
        ref = _factor(_row_scaled(J, D))
        xr = ref.solve(b)
        out['rel_diff'] = float(np.linalg.norm(x - xr) / np.linalg.norm(xr))
    out['rss_before_mib'] = rss0 / 1024
    out['rss_peak_mib'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def baseline() -> dict:
    import resource

    sys.path.insert(0, str(ROOT))
    import stableinv_ros.inversion.solve  # noqa: F401
    import stableinv_ros.models.ancf.manipulator  # noqa: F401
    return {'rss_peak_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def child(args):
    out = subprocess.run([sys.executable, __file__, '--child', json.dumps(args)],
                         capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, 'PYTHONPATH': str(ROOT)})
    if out.returncode != 0:
        raise RuntimeError(f'case {args} failed:\n{out.stderr[-2000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def fit_exponent(x, y) -> float:
    import numpy as np
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


HDR = (f"{'N':>3} {'dT s':>5} {'points':>6} {'nx':>4} {'unknowns':>9} {'S first s':>9} "
       f"{'S steady s':>10} {'LU s':>7} {'ratio':>6} {'S solve ms':>10} {'LU solve ms':>11} "
       f"{'S nnz':>10} {'LU nnz':>10} {'S rss':>6} {'LU rss':>6} {'growth':>7} {'|dx|/|x|':>9}")


def row(N, dT, repeat, compare):
    s = child([N, dT, 'structured', compare, repeat])
    q = child([N, dT, 'superlu', False, repeat])
    print(f"{N:>3} {dT:>5.2f} {s['points']:>6} {s['nx']:>4} {s['unknowns']:>9} "
          f"{s['first_s']:>9.3f} {s['factor_s']:>10.3f} {q['factor_s']:>7.3f} "
          f"{q['factor_s'] / s['factor_s']:>6.2f} {1e3 * s['solve_s']:>10.1f} "
          f"{1e3 * q['solve_s']:>11.1f} {s['nnz']:>10} {q['nnz']:>10} "
          f"{s['rss_peak_mib']:>6.0f} {q['rss_peak_mib']:>6.0f} {s['growth']:>7.1f} "
          + (f"{s['rel_diff']:>9.1e}" if 'rel_diff' in s else f"{'-':>9}"), flush=True)
    return s, q


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--big', action='store_true', help='also N = 40')
    ap.add_argument('--quick', action='store_true', help='fewer cases')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child is not None:
        spec = json.loads(a.child)
        print(json.dumps(baseline() if spec == 'baseline' else run_case(*spec)))
        return 0
    import platform
    print(f'linear solvers of the Simpson BVP, ANCF arm; python {platform.python_version()}, '
          f'{os.cpu_count()} CPUs; S = structured (ELIMINATION as in structured.py), '
          'LU = SuperLU natural order; ratio = LU / S steady')
    print(f"import-only subprocess: ru_maxrss {child('baseline')['rss_peak_mib']:.0f} MiB")
    print('\n1. mesh, dT = 0.36 s')
    print(HDR)
    Ns = (2, 6) if a.quick else ((2, 4, 6, 8, 10, 20, 40) if a.big else (2, 4, 6, 8, 10, 20))
    res = [row(N, 0.36, 2 if N <= 10 else 1, N <= 10) for N in Ns]
    sel = [i for i, N in enumerate(Ns) if N >= 4]
    nx = [res[i][0]['nx'] for i in sel]
    unk = [res[i][0]['unknowns'] for i in sel]
    ts = [res[i][0]['factor_s'] for i in sel]
    tq = [res[i][1]['factor_s'] for i in sel]
    print(f'   exponents (N >= 4): structured ~ nx^{fit_exponent(nx, ts):.2f} '
          f'(~ unknowns^{fit_exponent(unk, ts):.2f}), SuperLU ~ nx^{fit_exponent(nx, tq):.2f} '
          f'(~ unknowns^{fit_exponent(unk, tq):.2f})')
    print('\n2. horizon, N = 4')
    print(HDR)
    dTs = (0.25, 1.0) if a.quick else (0.25, 0.5, 1.0, 2.0)
    res = [row(4, dT, 2, True) for dT in dTs]
    pts = [r[0]['points'] for r in res]
    print(f"   exponents: structured ~ points^{fit_exponent(pts, [r[0]['factor_s'] for r in res]):.2f}"
          f", SuperLU ~ points^{fit_exponent(pts, [r[1]['factor_s'] for r in res]):.2f}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
