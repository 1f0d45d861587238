"""Soak: many pipeline runs in a row, quiet and with both cores busy; nothing may be lost.

ANCF arm, N = 10 for the inverse model and the plant, 1 kHz lockstep stream, the
node defaults (ordinary scheduling). Per run it prints whether the report calls the
run complete, the player's sent samples against the commands recorded and the
commands the plant reports received, max |z - z_d| and the wall time of the run;
then the lost samples of every run (must be 0), the spread of the tracking error
and of the wall time.

The first run starts from an empty solver cache: its solve time inside the pipeline
(the solver's own figure) is compared with the same solve alone in this process,
measured just before (the issue's aim: within 1.5x).

    .venv/bin/python benchmarks/soak.py [--runs 20] [--loaded 5] [--priority 0]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '92')

from stableinv_ros.errors import StableInvError  # noqa: E402
from stableinv_ros.pipeline import run_pipeline  # noqa: E402


def solve_alone(elements: int) -> float:
    """Wall time of the cold default ANCF solve in this process [s]."""
    from stableinv_ros.inversion.solve import problem_from_params, solve
    t0 = time.perf_counter()
    solve(problem_from_params({'model': 'ancf', 'elements': elements}))
    return time.perf_counter() - t0


def one_run(tmp: Path, i: int, cache: Path, elements: int, priority: int) -> dict:
    t0 = time.monotonic()
    try:
        rep = run_pipeline(output=tmp / f'run{i}.mcap', model='ancf',
                           problem={'elements': elements}, cache_dir=str(cache),
                           log_dir=tmp / f'logs{i}', thread_priority=priority,
                           verbose=False)
    except StableInvError as exc:
        return {'ok': False, 'error': str(exc)[-300:], 'wall': time.monotonic() - t0}
    rep['wall'] = time.monotonic() - t0
    rep['ok'] = True
    return rep


def _num(value) -> str:
    """max |z - z_d| of a run, or '-' where an incomplete run has none."""
    return f'{value:>13.5f}' if value is not None else f'{"-":>13}'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--runs', type=int, default=20, help='runs on a quiet machine')
    ap.add_argument('--loaded', type=int, default=5, help='runs with a CPU hog per core')
    ap.add_argument('--elements', type=int, default=10)
    ap.add_argument('--priority', type=int, default=0, help='thread_priority of plant/player')
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix='stableinv_soak_'))
    cache = tmp / 'cache'
    alone = solve_alone(args.elements)
    print(f'cold ANCF N = {args.elements} solve alone (this process): {alone:.2f} s')
    rows = []
    print(f'{"run":>4} {"load":>5} {"complete":>8} {"sent":>5} {"rec":>5} {"plant":>5} '
          f'{"max err [deg]":>13} {"wall [s]":>8}')
    for i in range(args.runs + args.loaded):
        loaded = i >= args.runs
        hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                for _ in range(os.cpu_count() or 2)] if loaded else []
        try:
            rep = one_run(tmp, i, cache, args.elements, args.priority)
        finally:
            for h in hogs:
                h.kill()
                h.wait()
        rep['loaded'] = loaded
        rows.append(rep)
        if not rep['ok']:
            print(f'{i:>4} {"yes" if loaded else "no":>5} FAILED: {rep["error"]}')
            continue
        print(f'{i:>4} {"yes" if loaded else "no":>5} {str(rep["complete"]):>8} '
              f'{rep["samples_sent"]:>5} {rep["samples_recorded"]:>5} '
              f'{rep["plant_commands_received"]:>5} {_num(rep["max_abs_error_deg"])} '
              f'{rep["wall"]:>8.1f}')
        if i == 0:
            m = re.search(r'solve ([0-9.]+) s', rep['solver'])
            if m and '(from cache)' not in rep['solver']:
                inside = float(m.group(1))
                print(f'     cold solve inside the pipeline {inside:.2f} s = '
                      f'{inside / alone:.2f}x the solve alone')
    ok = [r for r in rows if r['ok']]
    lost = [(r['samples_sent'] or 0) - r['samples_recorded'] for r in ok]
    lost_plant = [(r['samples_sent'] or 0) - (r['plant_commands_received'] or 0) for r in ok]
    err = np.array([r['max_abs_error_deg'] for r in ok if r['complete']] or [np.nan])
    for name, sel in (('quiet', [r for r in ok if not r['loaded']]),
                      ('loaded', [r for r in ok if r['loaded']])):
        if not sel:
            continue
        wall = np.array([r['wall'] for r in sel])
        e = np.array([r['max_abs_error_deg'] for r in sel if r['complete']] or [np.nan])
        print(f'{name}: {len(sel)} runs, complete {sum(r["complete"] for r in sel)}, '
              f'max err {e.min():.5f}-{e.max():.5f} deg, wall p50 {np.median(wall):.1f} s, '
              f'max {wall.max():.1f} s')
    print(f'failed runs: {len(rows) - len(ok)}; lost samples per run (recording): '
          f'{sorted(set(lost))}; (plant): {sorted(set(lost_plant))}; '
          f'max err spread {err.max() - err.min():.2e} deg')
    bad = len(rows) != len(ok) or any(lost) or any(lost_plant) or \
        not all(r['complete'] for r in ok)
    print('RESULT: ' + ('some run lost samples or failed' if bad else
                        'every run complete, no sample lost'))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
