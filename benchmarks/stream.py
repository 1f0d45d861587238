"""Streaming benchmark: player period jitter at 100 Hz and 1 kHz, plant real-time factor.

Runs the whole pipeline (separate processes, LOCALHOST discovery, its own domain id)
with the recorder on the wall clock, so the log times of the commands are their
arrival times at a third process. For each case it prints the period jitter
|dt - 1/rate| of the commands during the stream (p50 / p99 / max) and the plant's
achieved real-time factor over the stream (sim-time span / wall-time span of its
output samples). The plant's step equals the stream period and it runs in lockstep
(as in the pipeline); the last case is 1 kHz without lockstep for comparison.

    .venv/bin/python benchmarks/stream.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '91')

from stableinv_ros.pipeline import run_pipeline  # noqa: E402
from stableinv_ros.recording.reader import read_recording  # noqa: E402


def measure(path, rate):
    rec = read_recording(path)
    cmd = [r[1] for r in rec.raw if r[0].endswith('/commands')]
    t = np.array(cmd) * 1e-9
    jitter = np.abs(np.diff(t) - 1.0 / rate) * 1e3
    out = [(r[1] * 1e-9, rec.decode(r[0], r[3]).header.stamp) for r in rec.raw
           if r[0] == '/plant_node/output']
    wall = np.array([w for w, _ in out])
    sim = np.array([s.sec + 1e-9 * s.nanosec for _, s in out])
    inside = (wall >= t[0]) & (wall <= t[-1])
    rtf = (sim[inside][-1] - sim[inside][0]) / (wall[inside][-1] - wall[inside][0])
    return {'n': len(t), 'p50_ms': np.percentile(jitter, 50), 'p99_ms': np.percentile(jitter, 99),
            'max_ms': jitter.max(), 'rtf': rtf}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true', help='two-link arm only')
    args = ap.parse_args(argv)
    cases = [('two_arm', 100.0, True, None), ('two_arm', 1000.0, True, None),
             ('two_arm', 1000.0, False, None)]
    if not args.quick:
        cases.append(('ancf', 1000.0, True, 10))
    tmp = Path(tempfile.mkdtemp(prefix='stableinv_bench_'))
    print(f'{"model":8s} {"rate":>6s} {"lockstep":>8s} {"samples":>7s} '
          f'{"p50 ms":>7s} {"p99 ms":>7s} {"max ms":>7s} {"RTF":>6s} {"max err deg":>11s}')
    for i, (model, rate, lockstep, elements) in enumerate(cases):
        path = tmp / f'case{i}.mcap'
        problem = {'elements': elements} if elements else None
        rep = run_pipeline(output=path, model=model, problem=problem, rate=rate,
                           lockstep=lockstep, settle=0.3, record_sim_time=False,
                           log_dir=tmp / f'logs{i}', verbose=False)
        m = measure(path, rate)
        print(f'{model:8s} {rate:6.0f} {str(lockstep):>8s} {m["n"]:7d} {m["p50_ms"]:7.3f} '
              f'{m["p99_ms"]:7.3f} {m["max_ms"]:7.3f} {m["rtf"]:6.3f} '
              f'{rep["max_abs_error_deg"]:11.4f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
