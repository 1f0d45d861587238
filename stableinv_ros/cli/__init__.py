"""The ``stableinv`` command.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``; the module adds its parser and sets ``func`` to a
callable ``func(args) -> int``. Errors derived from StableInvError end the
command with their message on stderr and a non-zero exit code, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import StableInvError

# Sub-command modules, in the order they appear in --help.
_COMMANDS = ('solve', 'study', 'modes', 'simulate', 'replay', 'report', 'repair')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='stableinv',
        description='Stable inversion of flexible non-minimum-phase manipulators '
                    '(Druecker & Seifried), with simulation, replay and reports.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f'{__name__}.{name}').register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except StableInvError as exc:
        print(f'stableinv {args.command}: error: {exc}', file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f'stableinv {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
