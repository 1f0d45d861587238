"""Fast motions of the ANCF arm (the quasi-static guard, README "Initial guess"): Newton
steps, factorisations, the attempts made, wall time and u_ffw of this tree against an
older one, each tree in its own subprocess.

    .venv/bin/python benchmarks/fast_motions.py [--before OLD_TREE] [--elements 2,4,6]

(OLD_TREE: ``git worktree add /tmp/old <commit>``.) Requests: 0 -> 10, 30, 45, 60, 90 deg
in 0.3-2 s (12 of them, most deflecting the quasi-static arm beyond 5 % of its length),
approximated conditions, h = 0.01 s, every solve of a tree in one process with the
memory kept (the solver node's case). Figures only, no asserts.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REQUESTS = [(10, 0.5), (30, 0.5), (45, 0.5), (45, 1.0), (60, 0.5), (60, 1.0), (90, 0.5),
            (90, 1.0), (30, 0.3), (10, 1.0), (30, 1.0), (60, 2.0)]


def run(elements: int, path: str) -> None:
    """In the child: solve every request, write {request: outcome} as JSON to path."""
    import time

    from stableinv_ros.inversion.runtime import keep_freed_memory
    from stableinv_ros.inversion.solve import Problem, solve
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest

    out = {}
    with keep_freed_memory():
        for deg, T in REQUESTS:
            problem = Problem(model=AncfManipulator(elements=elements),
                              z_d=RestToRest.from_degrees(0.0, deg, T), step=0.01)
            t = time.perf_counter()
            try:
                r = solve(problem)
            except Exception as exc:  # noqa: BLE001 - a failure is a figure here
                out[f'{deg} {T}'] = {'fail': type(exc).__name__,
                                     'wall_s': time.perf_counter() - t}
                continue
            nw = r.meta['newton']
            out[f'{deg} {T}'] = {'wall_s': time.perf_counter() - t, 'it': nw['iterations'],
                                 'lu': nw['factorisations'], 'attempts': r.meta['attempts'],
                                 'scaled': r.meta['continuation'].get('scaled'),
                                 'u': r.u.ravel().tolist()}
    with open(path, 'w') as f:
        json.dump(out, f)


def child(elements: int, tree: Path) -> dict:
    with tempfile.NamedTemporaryFile(suffix='.json') as f:
        subprocess.run([sys.executable, __file__, '--child', str(elements), f.name],
                       check=True, cwd=ROOT, env={**os.environ, 'PYTHONPATH': str(tree)})
        return json.load(open(f.name))


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', type=Path, help='an older tree (a git worktree)')
    ap.add_argument('--elements', default='2,4,6')
    ap.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        run(int(a.child[0]), a.child[1])
        return 0
    trees = [('new', ROOT)] + ([('old', a.before.resolve())] if a.before else [])
    for N in (int(x) for x in a.elements.split(',')):
        res = {k: child(N, tree) for k, tree in trees}
        total = {k: 0.0 for k, _ in trees}
        print(f'N = {N}: request (deg, s) | ' + ' | '.join(
            f'{k}: steps/LUs, wall s, attempts' for k, _ in trees) + ' | max|du|/max|u|')
        for deg, T in REQUESTS:
            key = f'{deg} {T}'
            cells = []
            for k, _ in trees:
                x = res[k][key]
                total[k] += x['wall_s']
                if 'fail' in x:
                    cells.append(f"{k}: {x['fail']} after {x['wall_s']:.3f} s")
                    continue
                scaled = f" (scaled {x['scaled']:.2f})" if x.get('scaled') else ''
                cells.append(f"{k}: {x['it']}/{x['lu']}, {x['wall_s']:.3f}, "
                             f"{len(x['attempts'])} attempt(s) from "
                             f"{x['attempts'][-1].split(':')[0]}{scaled}")
            diff = ''
            if len(trees) == 2 and all('u' in res[k][key] for k, _ in trees):
                u1, u0 = (np.asarray(res[k][key]['u']) for k, _ in trees)
                diff = (f'{np.abs(u1 - u0).max() / np.abs(u0).max():.1e}'
                        if u0.shape == u1.shape else 'other grids')
            print(f'  {key:8s} | ' + ' | '.join(cells) + f' | {diff}', flush=True)
        print('  total wall: ' + ', '.join(f'{k} {v:.2f} s' for k, v in total.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
