"""``stableinv report FILE.mcap [--plot DIR] [--json]``: figures of merit of a recorded run.

Reads the recording alone (no ROS needed): max and RMS |z - z_d| [deg], the
residual oscillation after tf, the samples the player sent and the commands the
recording holds. A run with holes (a truncated file, samples the player sent but
the file or the plant lacks, a file that ends before the stream does) is reported
as incomplete with its reasons, without figures, and ends with exit code 8.
``--json`` prints exactly the keys complete, incomplete_reasons, max_abs_error_deg,
rms_error_deg, residual_oscillation_deg, samples_sent, samples_recorded (the three
figures null for an incomplete run).
A missing, empty or corrupt file ends with a clear message and exit code 6.
"""
from __future__ import annotations

import json
import sys

from ..errors import IncompleteRunError


def register(sub):
    p = sub.add_parser('report', help='figures of merit and plots of a recorded run (MCAP)',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('file', metavar='FILE.mcap', help='recording written by recorder_node')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    p.set_defaults(func=run)


def run(args) -> int:
    # here: the other commands start without mcap
    from ..recording.analysis import format_report, metrics, report_dict, run_data
    run_ = run_data(args.file)
    rep = metrics(run_)
    if args.json:
        print(json.dumps(report_dict(rep), indent=2))
    else:
        print(f'{args.file}' + (' (truncated: read up to its last complete chunk)'
                                if rep['truncated'] else ''))
        print(format_report(rep, indent='  '))
    if args.plot and not rep['complete']:
        # no figure from a broken run (the plots were written unmarked before)
        print('  no plots: the run is incomplete', file=sys.stderr)
    elif args.plot:
        from ..plots.run import plot_run
        for path in plot_run(run_, args.plot):
            if not args.json:
                print(f'  wrote {path}')
    return 0 if rep['complete'] else IncompleteRunError.exit_code
