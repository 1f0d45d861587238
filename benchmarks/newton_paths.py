"""Does u_ffw depend on Newton's path? The default solve against full Newton, over a sweep.

    .venv/bin/python benchmarks/newton_paths.py [--before OLD_TREE]

For ANCF N = 2 and 4 and the two-link arm, several rest-to-rest motions and both
boundary conditions: the default solve (chord steps, error-based stop) against the
same solve with a fresh factor on every step (full Newton, run to the error-based stop
or its round-off floor). Prints steps / factorisations of each and max |du_ffw| /
max |u_ffw|, and the error estimate full Newton ended at (its round-off floor where it
is above xtol = 10 tol). With --before, the same for an older tree's default path (e.g.
the residual-only stop: ``git worktree add /tmp/old 7e47681``). Each tree runs in its
own subprocess. Figures only, no asserts.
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
MOTIONS = [(30, 1.0), (10, 0.5), (60, 1.0), (90, 0.6), (5, 0.2), (45, 2.0)]


def cases():
    out = [('ancf', N, a, T, bc) for N in (2, 4) for a, T in MOTIONS
           for bc in ('approx', 'original')]
    out += [('two_arm', 0, a, T, bc) for a, T in [(30, 1.0), (20, 0.5), (40, 2.0)]
            for bc in ('approx', 'original')]
    return out


def run(mode: str, path: str) -> None:
    """In the child: solve every case, write {case: u or failure} as JSON to path."""
    from stableinv_ros.inversion import newton as nm
    from stableinv_ros.inversion.solve import Problem, solve
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.models.two_arm import TwoArm
    from stableinv_ros.trajectories import RestToRest

    if mode == 'full':
        nm.CHORD_CONTRACTION = 0.0
        nm.CHORD_MAX_STEPS = 0
    out = {}
    for c in cases():
        model = AncfManipulator(elements=c[1]) if c[0] == 'ancf' else TwoArm()
        try:
            r = solve(Problem(model=model, z_d=RestToRest.from_degrees(0.0, c[2], c[3]),
                              bc=c[4]))
        except Exception as exc:  # noqa: BLE001 - reported as the case's outcome
            out[repr(c)] = {'fail': type(exc).__name__}
            continue
        m = r.meta['newton']
        out[repr(c)] = {'u': r.u.ravel().tolist(), 'it': m['iterations'],
                        'lu': m['factorisations'], 'err': m.get('error_estimate')}
    with open(path, 'w') as f:
        json.dump(out, f)


def child(mode: str, tree: Path) -> dict:
    with tempfile.NamedTemporaryFile(suffix='.json') as f:
        subprocess.run([sys.executable, __file__, '--child', mode, f.name], check=True,
                       cwd=ROOT, env={**os.environ, 'PYTHONPATH': str(tree)})
        return json.load(open(f.name))


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', type=Path, help='an older tree (a git worktree)')
    ap.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        run(*a.child)
        return 0
    runs = {'default': child('default', ROOT), 'full': child('full', ROOT)}
    if a.before is not None:
        runs['before'] = child('default', a.before.resolve())
    cols = [k for k in ('default', 'before') if k in runs]
    print('case (model, N, deg, s, bc) | ' + ' | '.join(
        f'{k}: steps/LUs, du_ffw vs full' for k in cols) + ' | full: steps/LUs, error estimate')
    worst = {k: {} for k in cols}
    for c in cases():
        key = repr(c)
        f = runs['full'][key]
        row = []
        for k in cols:
            x = runs[k][key]
            if 'fail' in x or 'fail' in f:
                row.append(f"{x.get('fail', 'converged')}" + ('' if 'fail' not in f
                                                              else f" (full: {f['fail']})"))
                continue
            u, ref = np.array(x['u']), np.array(f['u'])
            rel = float(np.abs(u - ref).max() / np.abs(ref).max())
            worst[k][c[4]] = max(worst[k].get(c[4], 0.0), rel)
            row.append(f"{x['it']}/{x['lu']}, {rel:.1e}")
        full = 'failed' if 'fail' in f else (
            f"{f['it']}/{f['lu']}, " + (f"{f['err']:.1e}" if f.get('err') is not None else '-'))
        print(f"{key} | " + ' | '.join(row) + f' | {full}')
    for k in cols:
        print(f'worst du_ffw vs full Newton, {k}: ' + ', '.join(
            f'{bc} {v:.1e}' for bc, v in sorted(worst[k].items())))
    return 0


if __name__ == '__main__':
    sys.exit(main())
