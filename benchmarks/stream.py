"""Streaming benchmark: player period jitter at 100 Hz and 1 kHz, plant real-time factor.

Runs the whole pipeline (separate processes, LOCALHOST discovery, its own domain id)
with the recorder on the wall clock. For each case it prints
  send:  the player's own wall-clock jitter |dt - 1/rate| between successive commands
         (p50 / p99 / max; from its final /diagnostics status), and its median period;
  recv:  the same jitter of the commands' arrival times at the recorder (a third process);
  RTF:   the plant's achieved real-time factor over the stream (sim-time span / wall-time
         span of its output samples); with lockstep the period is 1/(rate RTF), so the
         jitter includes that slow-down;
  err:   max |z - z_d| of the run [deg];
  floor: p99 / max lateness [ms] of a bare SCHED_FIFO sleeper process waking every
         1/rate s while the case runs (it does nothing else): what the machine itself
         adds to any wake-up here. On a shared virtual machine the host deschedules
         whole vCPUs for up to tens of ms now and then; no node code can go below it.
The plant's step equals the stream period and it runs in lockstep (as in the
pipeline); one case is 1 kHz without lockstep, one samples u_ffw at the start of
each hold interval instead of its middle (the 0.3 deg of numerics.md Sec. 4).

    .venv/bin/python benchmarks/stream.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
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
    return {'n': len(t), 'p50': np.percentile(jitter, 50), 'p99': np.percentile(jitter, 99),
            'max': jitter.max(), 'rtf': rtf}


_SLEEPER = r'''
import os, signal, sys, time
period = float(sys.argv[1]); late = []; stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(60))
except (AttributeError, OSError):
    pass
due = time.monotonic() + period
while not stop:
    time.sleep(max(due - time.monotonic(), 0.0))
    now = time.monotonic()
    late.append(now - due)
    due = max(due + period, now)
print(' '.join(f'{x:.6f}' for x in late))
'''


class Floor:
    """A bare SCHED_FIFO sleeper at ``period`` in its own process (see the doc string)."""

    def __init__(self, period):
        self.proc = subprocess.Popen([sys.executable, '-c', _SLEEPER, repr(period)],
                                     stdout=subprocess.PIPE, text=True)

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=10)
        late = np.array([float(x) for x in out.split()] or [np.nan]) * 1e3
        return float(np.percentile(late, 99)), float(late.max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true', help='two-link arm only')
    args = ap.parse_args(argv)
    mid = 'midpoint'
    cases = [('two_arm', 100.0, True, None, mid), ('two_arm', 1000.0, True, None, mid),
             ('two_arm', 1000.0, False, None, mid)]
    if not args.quick:
        cases += [('ancf', 1000.0, True, 10, mid), ('ancf', 100.0, True, 10, mid),
                  ('ancf', 100.0, True, 10, 'start')]
    tmp = Path(tempfile.mkdtemp(prefix='stableinv_bench_'))
    print(f'{"model":8s} {"rate":>6s} {"sample":>8s} {"lockstep":>8s} {"samples":>7s} | '
          f'send jitter ms p50/p99/max (median period) | recv jitter ms p50/p99/max | '
          f'{"RTF":>5s} | err deg | floor ms p99/max')
    for i, (model, rate, lockstep, elements, sample_at) in enumerate(cases):
        path = tmp / f'case{i}.mcap'
        problem = {'elements': elements} if elements else None
        floor = Floor(1.0 / rate)
        try:
            rep = run_pipeline(output=path, model=model, problem=problem, rate=rate,
                               sample_at=sample_at, lockstep=lockstep, settle=0.3,
                               record_sim_time=False,
                               log_dir=tmp / f'logs{i}', verbose=False)
        finally:
            f99, fmax = floor.stop()
        m = measure(path, rate)
        err = (f'{rep["max_abs_error_deg"]:.4f}' if rep['max_abs_error_deg'] is not None
               else '  -   ')         # an incomplete run has no figure
        p = {k: float(v) for k, v in rep['player'].items() if k.endswith('_ms')}
        send = (f'{p.get("jitter_p50_ms", np.nan):6.3f}/{p.get("jitter_p99_ms", np.nan):7.3f}/'
                f'{p.get("jitter_max_ms", np.nan):7.3f} ({p.get("period_p50_ms", np.nan):.3f})')
        print(f'{model:8s} {rate:6.0f} {sample_at:>8s} {str(lockstep):>8s} {m["n"]:7d} | '
              f'{send:>33s} | '
              f'{m["p50"]:6.3f}/{m["p99"]:7.3f}/{m["max"]:7.3f}      | {m["rtf"]:5.3f} | '
              f'{err}  | {f99:6.3f}/{fmax:7.3f}', flush=True)
        if not rep['complete']:
            print('     incomplete: ' + '; '.join(rep['incomplete_reasons']), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
