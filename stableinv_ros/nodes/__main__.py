"""``python -m stableinv_ros.nodes <node> [--ros-args ...]``: a node as ``ros2 run`` starts it.

The same entry as the installed executables (``entry.py``): a SIGINT or SIGTERM while
the node's modules still import ends it with exit code 0 and no traceback. ``python -m
stableinv_ros.nodes.<node>`` runs the module itself, whose imports come before any
handler of the package, so a signal there is Python's KeyboardInterrupt (or death by
SIGTERM); the pipeline therefore starts its nodes this way.
"""
import sys

from .entry import NODES, run


def main(argv=None) -> int:
    argv = sys.argv if argv is None else argv
    if len(argv) < 2 or argv[1] not in NODES:
        print(f'usage: python -m stableinv_ros.nodes {{{",".join(NODES)}}} [--ros-args ...]',
              file=sys.stderr)
        return 2
    name = argv.pop(1)          # the node's own argv: as ros2 run gives it
    return run(name)


if __name__ == '__main__':
    sys.exit(main())
