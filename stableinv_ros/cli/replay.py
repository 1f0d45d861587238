"""``stableinv replay FILE.mcap [--rate R]``: republish a recording with its timing and QoS.

Every topic of the file is published again with the QoS its publishers offered
(``offered_qos_profiles``; a latched topic stays latched) and the original
spacing of the log times divided by ``--rate``. The exact recorded CDR bytes
are published (no re-encoding). Needs rclpy; ``--topics`` picks a subset,
``--loop`` repeats. Ends when the file is done (or on Ctrl-C).
"""
from __future__ import annotations

import sys

from ..errors import ParameterError


def register(sub):
    p = sub.add_parser('replay', help='republish a recorded run (MCAP) with its timing and QoS',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('file', metavar='FILE.mcap')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    p.add_argument('--topics', nargs='*', default=None, help='only these topics')
    p.add_argument('--loop', action='store_true', help='start again at the end')
    p.add_argument('--wait', type=float, default=0.5,
                   help='seconds to wait for subscribers before the first message (default 0.5)')
    p.set_defaults(func=run)


def run(args) -> int:
    if not (args.rate > 0 and args.rate < 1e6):
        raise ParameterError(f'--rate must be > 0, got {args.rate!r}')
    from ..recording.reader import read_recording   # here: the other commands start without mcap
    from ..recording.replay import replay
    rec = read_recording(args.file)
    n = replay(rec, rate=args.rate, topics=args.topics, loop=args.loop, wait=args.wait)
    print(f'replayed {n} messages from {args.file}'
          + (' (truncated file)' if rec.truncated else ''), file=sys.stderr)
    return 0
