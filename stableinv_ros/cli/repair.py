"""``stableinv repair FILE.mcap [--out FIXED.mcap]``: make a cut-short recording whole.

A recording whose recorder was killed (SIGKILL, power loss, full disk) has no
summary or footer, so rosbag2 and rosbags refuse it. This reads it sequentially up
to the first damaged record and writes every whole chunk and record before it
(schemas, channels with their QoS metadata, messages byte for byte, metadata
records) into a complete MCAP file with a fresh rosbag2 metadata record and
summary; by default FILE.repaired.mcap beside the input, which is never
overwritten. An intact file is rewritten the same way. A missing or unreadable
file ends with a clear message and exit code 6.
"""
from __future__ import annotations


def register(sub):
    p = sub.add_parser('repair', help='make a cut-short MCAP recording complete again',
                       description=__doc__.split('\n\n', 1)[1])
    p.add_argument('file', metavar='FILE.mcap', help='recording to repair (left untouched)')
    p.add_argument('--out', metavar='FIXED.mcap',
                   help='output file or folder (default: FILE.repaired.mcap beside FILE)')
    p.set_defaults(func=run)


def run(args) -> int:
    from ..recording.repair import repair   # here: the other commands start without mcap
    res = repair(args.file, args.out)
    sc = res.scan
    if not res.truncated:
        print(f'{res.source}: not truncated (complete MCAP, {sc.size} bytes)')
    else:
        where = ('in the summary section, after every message'
                 if sc.in_summary else 'in the data section')
        print(f'{res.source}: truncated: damage begins at byte {sc.damage_offset} of '
              f'{sc.size} ({where})')
        print(f'  {sc.reason}')
    print(f'recovered {res.message_count} messages on {len(res.counts)} topics:')
    width = max((len(t) for t in res.counts), default=0)
    for topic, n in sorted(res.counts.items()):
        print(f'  {topic:<{width}}  {n:>8}')
    kept = [m for m in res.metadata if m != 'rosbag2']
    print(f'kept {res.schemas} schemas, {res.channels} channels, {res.attachments} '
          f'attachments, metadata records: {", ".join(kept) or "none"}'
          + ('; rosbag2 metadata written from the recovered messages'
             if 'rosbag2' in res.metadata else ''))
    print(f'wrote {res.output}')
    return 0
