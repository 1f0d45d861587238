"""Closed loop at 1 kHz: the plant's real-time factor per integrator step.

The pipeline (ANCF N = 10 inverse model and plant, 1 kHz lockstep, player on the plant's
clock), recorded on the wall clock so that each plant output sample carries its sim
time (stamp) and its wall time (log time). The real-time factor over each window of
WINDOW s of wall time during the stream is d(sim)/d(wall); the table prints its mean,
p5 (the aim: >= 1.0) and minimum, the minimum over 0.5 s windows, and the lag of sim
time behind the wall clock since the stream's start (p95, max, at the end: bounded
where the plant keeps real time, growing where it does not; ``lag_ms``), with the
closed loop against an offline simulation of the same feedforward (the aim: within
0.05 deg).

Cases: the plant's integrator substeps per 1 ms step (0 = automatic, one 1 ms step;
4 = the old default, 0.25 ms), and the player's ``lead``: 0 = one sample per tick (the
serial lockstep), LEAD = samples sent ahead, stamped, queued by the plant; and the
plant's ``clock_divider`` (its /clock every that many steps while stamped commands run);
and the executor plant and player spin (their ``executor`` parameter), both in a
``spin_once`` loop (README "Executors"); and whether the plant paces its steps to the
wall clock (``real_time_factor`` 1, the normal run) or runs as fast as the loop allows
(0). Paced, the factor cannot exceed 1.0, and its windows scatter about 1.0 by the
samples' delivery jitter; unpaced, it is what the whole 1 kHz loop (plant, player, DDS,
recorder on the same two cores) could do: its p5 is the headroom above real time.

    .venv/bin/python benchmarks/closed_loop_rtf.py [--repeat 2] [--cases 0,1] [--priority 50]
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
os.environ.setdefault('ROS_DOMAIN_ID', '94')

from stableinv_ros.pipeline import run_pipeline  # noqa: E402
from stableinv_ros.recording.reader import read_recording  # noqa: E402

WINDOW = 0.1   # [s] wall time
LEAD = 20      # samples the player sends ahead in the third case (stamped commands)


def stream_times(path):
    """(wall, sim) [s] of the plant's output samples during the stream: the recorder's
    receive time and the sample's stamp."""
    rec = read_recording(path)
    cmd = np.array([r[1] for r in rec.raw if r[0].endswith('/commands')]) * 1e-9
    rows = [(r[1] * 1e-9, rec.decode(r[0], r[3]).header.stamp) for r in rec.raw
            if r[0] == '/plant_node/output']
    wall = np.array([w for w, _ in rows])
    sim = np.array([s.sec + 1e-9 * s.nanosec for _, s in rows])
    keep = (wall >= cmd[0]) & (wall <= cmd[-1])
    return wall[keep], sim[keep]


def _num(value, width, digits) -> str:
    """A figure, or '-' where an incomplete run has none."""
    return f'{value:{width}.{digits}f}' if value is not None else f'{"-":>{width}}'


def rtf_windows(wall, sim, window=WINDOW) -> np.ndarray:
    """Real-time factor of the plant over ``window``-s wall-time windows of the stream
    (``stream_times``)."""
    edges = np.arange(wall[0], wall[-1], window)
    s_at = np.interp(edges, wall, sim)
    return np.diff(s_at) / window


def lag_ms(wall, sim) -> np.ndarray:
    """How far the plant's sim time trails the wall clock at each output sample, since
    the stream's first one [ms] (``stream_times``). A plant that keeps real time has a
    bounded lag (the samples' delivery jitter, ~1 ms); one that does not, a growing
    one. The 0.1 s windows cannot tell these apart to better than that jitter over the
    window (outputs every 10 ms: +-1-2 %), so a paced plant's p5 stays just below 1.0."""
    return 1e3 * ((wall - wall[0]) - (sim - sim[0]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--cases', default='', help='only these case numbers, e.g. 0,5')
    ap.add_argument('--priority', type=int, default=0,
                    help='thread_priority of plant and player (0 = ordinary, the default)')
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix='stableinv_rtf_'))
    # (substeps, lead, clock_divider, executor, real-time factor of the plant's pacing:
    # 1 = paced to the wall clock, 0 = as fast as it can, what the loop could do)
    cases = [(0, 0, 1, 'single_threaded', 1.0), (0, 0, 1, 'events', 1.0),
             (4, 0, 1, 'single_threaded', 1.0), (0, LEAD, 1, 'single_threaded', 1.0),
             (0, LEAD, 5, 'single_threaded', 1.0), (0, LEAD, 5, 'events', 1.0),
             (0, 50, 10, 'single_threaded', 1.0), (0, LEAD, 5, 'events', 0.0),
             (0, 0, 1, 'events', 0.0)]
    pick = [int(c) for c in args.cases.split(',') if c] or range(len(cases))
    print(f'{"case":>4} {"executor":>15} {"substeps":>8} {"lead":>5} {"clock/":>6} '
          f'{"paced":>5} | '
          f'{"RTF mean":>8} {"p5":>6} {"min":>6} | {"0.5 s min":>9} | '
          f'{"lag p95 / max / end [ms]":>24} | {"vs offline [deg]":>16} | '
          f'{"max err [deg]":>13} | complete')
    for r in range(args.repeat):
        for i in pick:
            substeps, lead, divider, executor, pace = cases[i]
            path = tmp / f'rtf{r}_{i}.mcap'
            nodes = {'plant_node': {'substeps': substeps, 'clock_divider': divider,
                                    'executor': executor, 'thread_priority': args.priority},
                     'player_node': {'lead': lead, 'executor': executor,
                                     'thread_priority': args.priority}}
            rep = run_pipeline(output=path, model='ancf', problem={'elements': 10},
                               record_sim_time=False, offline=True, settle=0.3,
                               real_time_factor=pace,
                               node_params=nodes, log_dir=tmp / f'logs{r}_{i}', verbose=False)
            wall, sim = stream_times(path)
            w, w5, lag = rtf_windows(wall, sim), rtf_windows(wall, sim, 0.5), lag_ms(wall, sim)
            lags = f'{np.percentile(lag, 95):.1f} / {lag.max():.1f} / {lag[-1]:.1f}'
            print(f'{i:>4} {executor:>15} {substeps:>8} {lead:>5} {divider:>6} '
                  f'{"yes" if pace else "no":>5} | {w.mean():8.3f} '
                  f'{np.percentile(w, 5):6.3f} {w.min():6.3f} | {w5.min():9.4f} | '
                  f'{lags:>24} | {_num(rep.get("closed_loop_vs_offline_max_deg"), 16, 4)} | '
                  f'{_num(rep["max_abs_error_deg"], 13, 5)} | {rep["complete"]}', flush=True)
            if not rep['complete']:
                print('     incomplete: ' + '; '.join(rep['incomplete_reasons']), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
