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

#: playback speed factors taken (1e-9 turned a 5 s recording into 160 years)
RATE_RANGE = (1e-3, 1e3)
#: [s] longest wait for subscribers before the first message (inf waited forever)
WAIT_MAX = 60.0


def register(sub):
    p = sub.add_parser('replay', help='republish a recorded run (MCAP) with its timing and QoS',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('file', metavar='FILE.mcap')
    p.add_argument('--rate', type=float, default=1.0,
                   help=f'playback speed factor in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] '
                        '(default 1)')
    p.add_argument('--topics', nargs='*', default=None, help='only these topics')
    p.add_argument('--loop', action='store_true', help='start again at the end')
    p.add_argument('--wait', type=float, default=0.5,
                   help=f'seconds to wait for subscribers before the first message, 0 to '
                        f'{WAIT_MAX:g} (default 0.5)')
    p.set_defaults(func=run)


def run(args) -> int:
    if not RATE_RANGE[0] <= args.rate <= RATE_RANGE[1]:     # NaN fails too
        raise ParameterError(f'--rate must be in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}], '
                             f'got {args.rate!r}')
    if not 0.0 <= args.wait <= WAIT_MAX:
        raise ParameterError(f'--wait must be in [0, {WAIT_MAX:g}] s, got {args.wait!r}')
    from ..recording.reader import read_recording   # here: the other commands start without mcap
    from ..recording.replay import replay
    rec = read_recording(args.file)
    n = replay(rec, rate=args.rate, topics=args.topics, loop=args.loop, wait=args.wait)
    print(f'replayed {n} messages from {args.file}'
          + (' (truncated file)' if rec.truncated else ''), file=sys.stderr)
    return 0
