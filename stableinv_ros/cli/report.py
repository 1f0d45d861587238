"""``stableinv report FILE.mcap [--plot DIR] [--json]``: figures of merit of a recorded run.

Reads the recording alone (no ROS needed): max and RMS |z - z_d| [deg], the
residual oscillation after tf, the samples the player sent and the commands the
recording holds. ``--json`` prints exactly the keys max_abs_error_deg,
rms_error_deg, residual_oscillation_deg, samples_sent, samples_recorded.
A missing, empty or corrupt file ends with a clear message and exit code 6.
"""
from __future__ import annotations

import json

from ..recording.analysis import REPORT_KEYS, metrics, run_data


def register(sub):
    p = sub.add_parser('report', help='figures of merit and plots of a recorded run (MCAP)',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('file', metavar='FILE.mcap', help='recording written by recorder_node')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    p.set_defaults(func=run)


def run(args) -> int:
    run_ = run_data(args.file)
    rep = metrics(run_)
    if args.json:
        print(json.dumps({k: rep[k] for k in REPORT_KEYS}, indent=2))
    else:
        sent = rep['samples_sent']
        print(f'{args.file}' + (' (truncated: read up to its last complete chunk)'
                                if rep['truncated'] else ''))
        print(f'  max |z - z_d|            {rep["max_abs_error_deg"]:.4f} deg')
        print(f'  RMS |z - z_d|            {rep["rms_error_deg"]:.4f} deg')
        print(f'  residual after tf        {rep["residual_oscillation_deg"]:.4f} deg '
              f'(tf at {rep["tf_s"]:.3f} s)')
        print(f'  samples sent / recorded  {"?" if sent is None else sent} / '
              f'{rep["samples_recorded"]}')
    if args.plot:
        from ..plots.run import plot_run
        for path in plot_run(run_, args.plot):
            if not args.json:
                print(f'  wrote {path}')
    return 0
