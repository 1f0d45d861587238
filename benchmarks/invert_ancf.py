"""Benchmark of the stable inversion of the ANCF arm (paper Sec. 4): time and memory.

    .venv/bin/python benchmarks/invert_ancf.py [--repeat 1] [--quick] [--big]
        [--before OLD_TREE]

Every table measures both linear solvers in the same run: the structured
almost-block-diagonal factor (``inversion/structured.py``, ``linear_solver='auto'``,
the default) and the reference path, SuperLU in natural order; ratios are SuperLU /
structured, and u_ffw of the two is compared. With ``--before`` (a worktree of an
older commit, e.g. ``git worktree add /tmp/old 7e47681``) section 1 also runs that
tree's default path in the same run and prints old / new and how far its u_ffw is
from the new one.

Every case runs in a fresh subprocess, so its peak resident memory (ru_maxrss) is its
own; the import-only baseline of such a subprocess is printed for comparison.

1. Default settings (bc='approx', automatic dT, h = 0.01 s, 0 -> 30 deg in 1 s) for
   N = 4 and N = 10: wall time of ``solve`` (initial guess included), Newton
   iterations and factorisations, unknowns, LU fill, ru_maxrss; the later solves of
   the same process with the memory kept (the solver node's requests); tracemalloc peak
   (Python-level allocations, numpy arrays included; SuperLU's own memory is not
   seen by tracemalloc) in a second subprocess, because tracing slows the run.
2. Horizon: N = 4, dT = pre = post = 0.25, 0.5, 1, 2 s: time per grid point.
3. Mesh: N = 2, 4, 6, 8, 10, 20 (and 40 with --big) at dT = 0.36 s: time vs unknowns
   and vs the per-point size nx, fitted exponents, ru_maxrss. (N = 40, --big: double
   precision does not resolve its zero dynamics, which the approximated conditions
   at a given dT do not need; about 10 s and 3.5 GiB a solve.)
4. Where the time of one N = 4 and one N = 10 solve goes (structured solver).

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
#: section 1: solves timed after the first in the same process (the solver node's case)
LATER = 2


# -- one case, in the child process ----------------------------------------------------
def run_case(elements: int, dT: float, trace: bool, solver: str = 'auto',
             profile: bool = False, later: int = 0) -> dict:
    import resource
    import time
    import tracemalloc

    sys.path.insert(0, os.environ.get('STABLEINV_TREE', str(ROOT)))
    import numpy as np

    from stableinv_ros.inversion import newton as newton_module
    from stableinv_ros.inversion.collocation import Discretisation
    from stableinv_ros.inversion.solve import Problem, solve
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest

    if solver != 'default':
        newton_module.DEFAULT_LINEAR_SOLVER = solver
    clock = {'residual': 0.0, 'jacobian': 0.0, 'residual_calls': 0, 'jacobian_calls': 0}
    if profile:
        def timed(name, f):
            def g(*a, **k):
                t0 = time.perf_counter()
                try:
                    return f(*a, **k)
                finally:
                    clock[name] += time.perf_counter() - t0
                    clock[name + '_calls'] += 1
            return g
        Discretisation.residual = timed('residual', Discretisation.residual)
        Discretisation.jacobian = timed('jacobian', Discretisation.jacobian)
        if hasattr(Discretisation, 'block_jacobian'):   # the structured path's Jacobian
            Discretisation.block_jacobian = timed('jacobian', Discretisation.block_jacobian)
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
    later_s = []
    if later:
        # the solver node's later requests: it holds keep_freed_memory for its life
        # (a tree without inversion/runtime.py just solves again)
        try:
            from stableinv_ros.inversion.runtime import keep_freed_memory
        except ImportError:
            from contextlib import nullcontext as keep_freed_memory
        with keep_freed_memory():
            for _ in range(later + 1):       # the first one maps the memory it keeps
                t = time.perf_counter()
                solve(problem)
                later_s.append(time.perf_counter() - t)
        later_s = later_s[1:]
    m, nw = res.meta, res.meta['newton']
    return {'later_s': later_s,
            'elements': elements, 'pre': m['pre'], 'points': int(res.t.size),
            'unknowns': m['unknowns'], 'lu_nnz': m['lu_nnz'], 'wall_s': wall,
            'setup_s': m.get('setup_time_s'), 'newton_s': nw['time_s'],
            'factor_s': nw['factor_time_s'], 'iterations': nw['iterations'],
            'factorisations': nw['factorisations'], 'residual': nw['residual'][-1],
            'max_abs_u': float(np.abs(res.u).max()),
            'attempts': m.get('attempts'), 'tracemalloc_peak_mib': None if peak is None
            else peak / 2 ** 20, 'rss_before_mib': rss0 / 1024,
            'rss_peak_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            'linear_solver': nw['linear_solver'], 'nx': int(res.meta['unknowns'] // res.t.size),
            'u': res.u.ravel().tolist(), 'clock': clock}


def baseline() -> dict:
    import resource

    sys.path.insert(0, str(ROOT))
    import stableinv_ros.inversion.solve  # noqa: F401
    import stableinv_ros.models.ancf.manipulator  # noqa: F401
    return {'rss_peak_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


# -- the driver -----------------------------------------------------------------------
def child(args: list, tree: Path = ROOT) -> dict:
    out = subprocess.run([sys.executable, __file__, '--child', json.dumps(args)],
                         capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, 'PYTHONPATH': str(tree),
                              'STABLEINV_TREE': str(tree)})
    if out.returncode != 0:
        raise RuntimeError(f'case {args} failed:\n{out.stderr[-2000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def best(args: list, repeat: int, tree: Path = ROOT) -> dict:
    runs = [child(args, tree) for _ in range(repeat)]
    r = min(runs, key=lambda c: c['wall_s'])
    r['rss_peak_mib'] = max(c['rss_peak_mib'] for c in runs)
    return r


def pair(args: list, repeat: int, extra: tuple = ()):
    """The same case with the structured solver and with SuperLU: (structured, superlu, du)."""
    import numpy as np
    a = best(args + ['auto', *extra], repeat)
    b = best(args + ['superlu', *extra], repeat)
    ua, ub = np.array(a.pop('u')), np.array(b.pop('u'))
    du = float(np.linalg.norm(ua - ub) / np.linalg.norm(ub))
    if a['linear_solver'] != 'structured':
        print(f"    note: N = {a['elements']}: {a['linear_solver']}")
    return a, b, du


def one_lu(r) -> float:
    return r['factor_s'] / max(r['factorisations'], 1)


def note_attempts(r):
    """solve() retries other initial guesses when the rigid motion fails: say so."""
    if r.get('attempts') and len(r['attempts']) > 1:
        print(f"    N = {r['elements']}, dT = {r['pre']:.2f}: attempts {r['attempts']}")


def fit_exponent(x, y) -> float:
    import numpy as np
    if len(x) < 2:
        return float('nan')
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=1, help='subprocess runs per case (best)')
    ap.add_argument('--quick', action='store_true', help='fewer cases (a smoke run)')
    ap.add_argument('--big', action='store_true', help='also N = 40 in the mesh study')
    ap.add_argument('--before', type=Path,
                    help='tree with the old code (a git worktree): section 1 also runs its '
                         'default path, and prints old / new')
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

    print('1. default settings: bc=approx, automatic dT, h = 0.01 s; S = structured, '
          'LU = SuperLU; ratio = SuperLU / structured')
    print(f"{'N':>3} {'dT s':>5} {'unknowns':>9} {'it':>3} {'fact':>4} {'S wall s':>8} "
          f"{'LU wall s':>9} {'ratio':>6} {'S fact s':>8} {'LU fact s':>9} {'ratio':>6} "
          f"{'du_ffw':>8} {'S nnz':>9} {'LU nnz':>9} {'S rss':>6} {'LU rss':>6} {'target':>12}")
    targets = {4: 0.15, 10: 0.5}
    for N in ((4,) if a.quick else (4, 10)):
        r, q, du = pair([N, -1.0, False], a.repeat, (False, LATER))
        tgt = targets[N]
        print(f"{N:>3} {r['pre']:>5.2f} {r['unknowns']:>9} {r['iterations']:>3} "
              f"{r['factorisations']:>4} {r['wall_s']:>8.3f} {q['wall_s']:>9.3f} "
              f"{q['wall_s'] / r['wall_s']:>6.1f} {one_lu(r):>8.4f} {one_lu(q):>9.4f} "
              f"{one_lu(q) / one_lu(r):>6.1f} {du:>8.1e} {r['lu_nnz']:>9} {q['lu_nnz']:>9} "
              f"{r['rss_peak_mib']:>6.0f} {q['rss_peak_mib']:>6.0f} "
              f"{'<= %.2f s: ' % tgt + ('met' if r['wall_s'] <= tgt else 'NOT met'):>12}")
        print(f"    later solves in the same process, memory kept (as the solver node): "
              f"structured {min(r['later_s']):.3f} s, SuperLU {min(q['later_s']):.3f} s "
              f"(best of {LATER} x {a.repeat}): target <= {tgt:.2f} s "
              f"{'met' if min(r['later_s']) <= tgt else 'NOT met'} there, "
              f"{'met' if r['wall_s'] <= tgt else 'NOT met'} in a fresh process")
        if (r['iterations'], r['factorisations']) != (q['iterations'], q['factorisations']):
            print(f"    note: SuperLU path took {q['iterations']} it, {q['factorisations']} fact")
        note_attempts(r)
        if a.before is not None:
            import numpy as np
            b = best([N, -1.0, False, 'default', False, LATER], a.repeat, a.before.resolve())
            ub, ur = np.array(b.pop('u')), np.array(child([N, -1.0, False, 'auto'])['u'])
            print(f"    old path ({a.before}, its default solver {b['linear_solver']}): "
                  f"{b['iterations']} it, {b['factorisations']} fact, wall {b['wall_s']:.3f} s; "
                  f"old / new {b['wall_s'] / r['wall_s']:.2f}; later solves "
                  f"{min(b['later_s']):.3f} s, old / new "
                  f"{min(b['later_s']) / min(r['later_s']):.2f}; "
                  f"u_ffw old vs new "
                  f"{np.abs(ub - ur).max() / np.abs(ur).max():.1e} (max, relative)")

    print('\n2. horizon: N = 4, pre = post = dT (times per factorisation: one LU)')
    print(f"{'dT s':>5} {'points':>7} {'unknowns':>9} {'it':>3} {'fact':>4} {'S wall s':>8} "
          f"{'LU wall s':>9} {'ratio':>6} {'S LU ms':>8} {'LU LU ms':>8} {'ratio':>6} "
          f"{'S us/pt':>8} {'du_ffw':>8}")
    pts, ws, wq, ls, lq = [], [], [], [], []
    for dT in ((0.25, 1.0) if a.quick else (0.25, 0.5, 1.0, 2.0)):
        r, q, du = pair([4, dT, False], a.repeat)
        pts.append(r['points'])
        ws.append(r['wall_s'])
        wq.append(q['wall_s'])
        ls.append(one_lu(r))
        lq.append(one_lu(q))
        print(f"{dT:>5.2f} {r['points']:>7} {r['unknowns']:>9} {r['iterations']:>3} "
              f"{r['factorisations']:>4} {r['wall_s']:>8.3f} {q['wall_s']:>9.3f} "
              f"{q['wall_s'] / r['wall_s']:>6.1f} {1e3 * ls[-1]:>8.1f} {1e3 * lq[-1]:>8.1f} "
              f"{lq[-1] / ls[-1]:>6.1f} {1e6 * ls[-1] / r['points']:>8.0f} {du:>8.1e}")
        note_attempts(r)
    print(f'   fitted exponents vs points (horizon): one factorisation structured '
          f'^{fit_exponent(pts, ls):.2f}, SuperLU ^{fit_exponent(pts, lq):.2f}; whole solve '
          f'structured ^{fit_exponent(pts, ws):.2f}, SuperLU ^{fit_exponent(pts, wq):.2f}')

    print('\n3. mesh: dT = 0.36 s (the N = 4 automatic value)')
    print(f"{'N':>3} {'nx':>4} {'unknowns':>9} {'it':>3} {'fact':>4} {'S wall s':>8} "
          f"{'LU wall s':>9} {'ratio':>6} {'S LU s':>7} {'LU LU s':>7} {'ratio':>6} "
          f"{'S nnz':>10} {'LU nnz':>10} {'S rss':>6} {'LU rss':>6} {'du_ffw':>8}")
    nxs, unk, ws, wq, ls, lq = [], [], [], [], [], []
    Ns = (2, 6) if a.quick else ((2, 4, 6, 8, 10, 20, 40) if a.big else (2, 4, 6, 8, 10, 20))
    done = []
    for N in Ns:
        try:
            r, q, du = pair([N, 0.36, False], a.repeat)
        except RuntimeError as exc:
            last = [ln for ln in str(exc).splitlines() if ln.strip()][-1]
            print(f"{N:>3}  solve() failed before Newton: {last[-150:]}")
            print('      (the linear solvers alone, for every N: benchmarks/linear_solver.py)')
            continue
        done.append(N)
        nxs.append(r['nx'])
        unk.append(r['unknowns'])
        ws.append(r['wall_s'])
        wq.append(q['wall_s'])
        ls.append(one_lu(r))
        lq.append(one_lu(q))
        print(f"{N:>3} {r['nx']:>4} {r['unknowns']:>9} {r['iterations']:>3} "
              f"{r['factorisations']:>4} {r['wall_s']:>8.2f} {q['wall_s']:>9.2f} "
              f"{q['wall_s'] / r['wall_s']:>6.1f} {ls[-1]:>7.3f} {lq[-1]:>7.3f} "
              f"{lq[-1] / ls[-1]:>6.1f} {r['lu_nnz']:>10} {q['lu_nnz']:>10} "
              f"{r['rss_peak_mib']:>6.0f} {q['rss_peak_mib']:>6.0f} {du:>8.1e}")
        note_attempts(r)
    big = [i for i, N in enumerate(done) if N >= 4]
    sel = lambda v: [v[i] for i in big]
    if len(big) < 2:     # --quick: one mesh of N >= 4 (was printed as ^nan)
        print(f'   fitted exponents (N >= 4): not fitted, {len(big)} mesh of N >= 4 measured')
    else:
        print(f'   fitted exponents (N >= 4) vs nx (per-point size, fixed horizon): one factorisation '
              f'structured ^{fit_exponent(sel(nxs), sel(ls)):.2f}, SuperLU '
              f'^{fit_exponent(sel(nxs), sel(lq)):.2f}; vs unknowns: structured '
              f'^{fit_exponent(sel(unk), sel(ls)):.2f}, SuperLU ^{fit_exponent(sel(unk), sel(lq)):.2f}; '
              f'whole solve vs unknowns: structured ^{fit_exponent(sel(unk), sel(ws)):.2f}, SuperLU '
              f'^{fit_exponent(sel(unk), sel(wq)):.2f}')

    print('\n4. where the time goes (structured solver, one run each, timers on)')
    for N in ((4,) if a.quick else (4, 10)):
        r = child([N, -1.0, False, 'auto', True])
        c = r['clock']
        lin = r['factor_s']
        other = r['newton_s'] - c['residual'] - c['jacobian'] - lin
        print(f"   N = {N}: whole {r['wall_s']:.3f} s = setup/guess {r['setup_s']:.3f} "
              f"+ Newton {r['newton_s']:.3f} [residual {c['residual']:.3f} "
              f"({c['residual_calls']} calls), Jacobian assembly {c['jacobian']:.3f} "
              f"({c['jacobian_calls']}), factorisation {lin:.3f} ({r['factorisations']}), "
              f"solves + rest {other:.3f}] + after Newton "
              f"{r['wall_s'] - r['setup_s'] - r['newton_s']:.3f}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
