"""The coarse start of N >= 8 (guesses 'coarse', README "Initial guess") over a sweep of
requests: Newton steps, factorisations, wall time and u_ffw of this tree against an
older one, each in its own subprocess, alternating.

    .venv/bin/python benchmarks/coarse_guess.py --before OLD_TREE [--elements 8,10,20]
        [--repeat 1] [--bc approx,original] [--requests NAME,NAME]

(OLD_TREE: ``git worktree add /tmp/old <commit>``.) Requests: 0 -> 30 deg in 1 s,
90 deg in 1 s, 30 deg in 0.6 s, -20 -> 40 deg in 2 s, waypoints 0 -> 20 -> -10 deg,
gravity, a 0.5 kg tip payload. Wall times are of the second solve in the process
(memory kept, the solver node's case), best of --repeat. Figures only, no asserts.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REQUESTS = ['30deg 1s', '90deg 1s', '30deg 0.6s', '-20->40deg 2s', 'waypoints',
            'gravity', 'payload 0.5kg']


def request(name, elements):
    from stableinv_ros.models.ancf.manipulator import AncfManipulator
    from stableinv_ros.trajectories import RestToRest, Waypoints
    model = AncfManipulator(elements=elements)
    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    if name == '90deg 1s':
        z_d = RestToRest.from_degrees(0.0, 90.0, 1.0)
    elif name == '30deg 0.6s':
        z_d = RestToRest.from_degrees(0.0, 30.0, 0.6)
    elif name == '-20->40deg 2s':
        z_d = RestToRest.from_degrees(-20.0, 40.0, 2.0)
    elif name == 'waypoints':
        z_d = Waypoints.from_degrees([0.0, 20.0, -10.0], [1.0, 1.0], [0.3])
    elif name == 'gravity':
        model = AncfManipulator(elements=elements, gravity=9.81)
    elif name == 'payload 0.5kg':
        model = AncfManipulator(elements=elements, tip_mass=0.5)
    return model, z_d


def child(elements, name, bc) -> dict:
    import time

    sys.path.insert(0, os.environ['STABLEINV_TREE'])
    from stableinv_ros.inversion.runtime import keep_freed_memory
    from stableinv_ros.inversion.solve import Problem, solve
    model, z_d = request(name, elements)
    problem = Problem(model=model, z_d=z_d, step=0.01, bc=bc)
    walls = []
    try:
        with keep_freed_memory():
            for _ in range(2):
                t = time.perf_counter()
                res = solve(problem)
                walls.append(time.perf_counter() - t)
    except Exception as exc:     # a failure is a figure here
        return {'error': f'{type(exc).__name__}: {exc}'[:200]}
    nw = res.meta['newton']
    return {'wall_s': walls[-1], 'steps': nw['iterations'], 'factorisations': nw['factorisations'],
            'error_estimate': nw['error_estimate'], 'attempts': res.meta.get('attempts'),
            'u': res.u.ravel().tolist()}


def run(tree, args):
    env = dict(os.environ, STABLEINV_TREE=str(tree))
    out = subprocess.run([sys.executable, __file__, '--child', json.dumps(args)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', required=False, help='older tree (a git worktree)')
    ap.add_argument('--elements', default='8,10,20')
    ap.add_argument('--bc', default='approx')
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--requests', default=','.join(REQUESTS))
    ap.add_argument('--child', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(*json.loads(a.child))))
        return 0
    trees = [('new', ROOT)] + ([('old', Path(a.before))] if a.before else [])
    print(f"{'N':>3} {'bc':8} {'request':16} " + '  '.join(
        f'{k}: steps/fact  wall [s]' for k, _ in trees) + '  max|du|/max|u|')
    tot = {k: 0.0 for k, _ in trees}
    for N in (int(x) for x in a.elements.split(',')):
        for bc in a.bc.split(','):
            for name in a.requests.split(','):
                res = {}
                for _ in range(a.repeat):
                    for k, tree in trees:
                        r = run(tree, [N, name, bc])
                        if k not in res or r.get('wall_s', 1e9) < res[k].get('wall_s', 1e9):
                            res[k] = r
                cells = []
                for k, _ in trees:
                    r = res[k]
                    if 'error' in r:
                        cells.append(f"{k}: {r['error'][:40]}")
                        continue
                    tot[k] += r['wall_s']
                    cells.append(f"{k}: {r['steps']:>2}/{r['factorisations']}  {r['wall_s']:7.3f}")
                diff = ''
                if len(trees) == 2 and all('u' in res[k] for k, _ in trees):
                    u0, u1 = (np.asarray(res[k]['u']) for k, _ in trees)
                    diff = (f'{np.abs(u1 - u0).max() / np.abs(u0).max():.1e}'
                            if u0.shape == u1.shape else 'other grids')
                for k, _ in trees:
                    if len(res[k].get('attempts') or []) > 1:
                        diff += f"  {k} attempts: {'; '.join(res[k]['attempts'])[:150]}"
                print(f'{N:>3} {bc:8} {name:16} ' + '  '.join(cells) + '  ' + diff, flush=True)
    print('total wall (requests solved): ' + ', '.join(f'{k} {v:.2f} s' for k, v in tot.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
