"""Hopeless requests: wall time to the error, before and after early failure.

Requests the method cannot meet (README "Hopeless requests"), each run as the
CLI in a fresh process (imports included), with the code of this tree ("after") and,
if given, with an older tree ("before", e.g. a worktree of the commit before the
early-failure change):

    (a) stableinv solve ancf --duration 0.05              30 deg in 0.05 s: too fast
        (and the same on the 10-element arm)
    (b) stableinv solve ancf --u-max 0.1                  actuator limit 0.1 rad/s
    (c) stableinv solve two-arm --duration 0.2            into |beta| -> 48.2 deg
    (d) stableinv solve ancf --youngs-modulus 1e5         a 120x softer arm, 30 deg in 1 s
    (e) stableinv solve ancf --elements 2 --youngs-modulus 1e6 --duration 0.3
        ((d) and (e): moderate first corrections, so only the creep test applies)

    git worktree add /tmp/before 49648f6
    .venv/bin/python benchmarks/hopeless.py --before /tmp/before [--repeat 3]
    git worktree remove --force /tmp/before

Without --before the "before" column shows the times measured when the change was
made, median of 3 runs each, both trees on the same 2-core machine one after the
other (the machine is shared with other test runs: timings are noisy; earlier
single runs of (a) before took 19.8 s and 27.4 s):

    request                      before            after
    (a) ancf, 4 elements          5.5 s  (exit 4)   0.74 s  (exit 4)
    (a) ancf, 10 elements        31.9 s  (exit 4)   2.5 s   (exit 4)
    (b) ancf --u-max 0.1          1.23 s (exit 6)   0.34 s  (exit 6)
    (c) two-arm --duration 0.2    0.56 s (exit 3)   0.37 s  (exit 3)

and for the creep test (2026-12-17, one run each, `--before` a worktree of 3279f05):

    (d) ancf, E = 1e5 Pa         56.3 s  (exit 4)  43.0 s   (exit 4)
    (e) ancf, 2 el., E = 1e6 Pa   8.74 s (exit 4)   6.37 s  (exit 4)

(the issue quotes 105 s for (a) on a loaded machine). Times include the start of
Python and the imports (~0.3 s); the message printed is the CLI's error of the
last run.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REQUESTS = [
    ('(a) ancf, 4 elements, 30 deg in 0.05 s', ['solve', 'ancf', '--duration', '0.05']),
    ('(a) ancf, 10 elements, 30 deg in 0.05 s',
     ['solve', 'ancf', '--elements', '10', '--duration', '0.05']),
    ('(b) ancf, u_max = 0.1 rad/s', ['solve', 'ancf', '--u-max', '0.1']),
    ('(c) two-arm, 30 deg in 0.2 s', ['solve', 'two-arm', '--duration', '0.2']),
    # moderate first corrections: only the creep test applies
    ('(d) ancf, E = 1e5 Pa (120x softer), 30 deg in 1 s',
     ['solve', 'ancf', '--youngs-modulus', '1e5']),
    ('(e) ancf, 2 elements, E = 1e6 Pa, 30 deg in 0.3 s',
     ['solve', 'ancf', '--elements', '2', '--youngs-modulus', '1e6', '--duration', '0.3']),
]
MEASURED_BEFORE = {REQUESTS[0][0]: (5.5, 4), REQUESTS[1][0]: (31.9, 4),
                   REQUESTS[2][0]: (1.23, 6), REQUESTS[3][0]: (0.56, 3),
                   REQUESTS[4][0]: (56.3, 4), REQUESTS[5][0]: (8.74, 4)}


def run_cli(tree: Path, argv, repeat: int):
    """(wall times, exit code, error message) of ``stableinv argv`` run from ``tree``."""
    times, rc, message = [], None, ''
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = 'import sys; from stableinv_ros.cli import main; sys.exit(main())'
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            t = time.perf_counter()
            proc = subprocess.run([sys.executable, '-c', code, *argv,
                                   '--out', str(Path(tmp) / 'r.npz')],
                                  cwd=tree, env=env, capture_output=True, text=True)
            times.append(time.perf_counter() - t)
            rc = proc.returncode
            lines = proc.stderr.replace('\r', '\n').splitlines()
            errors = [i for i, line in enumerate(lines) if 'error:' in line]
            message = '\n'.join(lines[errors[0]:]) if errors else proc.stderr[-500:]
    return times, rc, message


def _times(times) -> str:
    text = f'{statistics.median(times):7.2f} s'
    return text + (f' (median of {len(times)}: {min(times):.2f}-{max(times):.2f} s)'
                   if len(times) > 1 else '')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--before', type=Path, help='tree with the old code (a git worktree)')
    ap.add_argument('--repeat', type=int, default=1, help='runs per request and tree')
    args = ap.parse_args()
    print(f'hopeless requests, CLI wall time to the error ({os.cpu_count()} CPUs; '
          'shared machine, timings noisy)')
    for title, argv in REQUESTS:
        print(f'\n{title}: stableinv {" ".join(argv)}')
        if args.before is not None:
            t_b, rc_b, msg_b = run_cli(args.before.resolve(), argv, args.repeat)
            print(f'  before: {_times(t_b)}  exit {rc_b}')
            print('          ' + msg_b.replace('\n', '\n          '))
        else:
            t_b, rc_b = MEASURED_BEFORE[title]
            print(f'  before: {t_b:7.2f} s  exit {rc_b}   (median measured when the change was made)')
        t_a, rc_a, msg_a = run_cli(ROOT, argv, args.repeat)
        print(f'  after:  {_times(t_a)}  exit {rc_a}')
        print('          ' + msg_a.replace('\n', '\n          '))


if __name__ == '__main__':
    main()
