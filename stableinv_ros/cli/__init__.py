"""The ``stableinv`` command.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``; the module adds its parser and sets ``func`` to a
callable ``func(args) -> int``. Errors derived from StableInvError end the
command with their message on stderr and a non-zero exit code, never a traceback;
with ``--json`` stdout then holds {"error", "error_type", "exit_code"}. A flag given
that the request would ignore (another arm's, another desired output's) is refused
(``given_flags``).
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys

from ..errors import StableInvError

# Sub-command modules, in the order they appear in --help.
_COMMANDS = ('solve', 'study', 'modes', 'simulate', 'replay', 'report', 'repair')


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (its default prints the whole usage block
    first: 22 lines for one bad flag of solve)."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog='stableinv',
        description='Stable inversion of flexible non-minimum-phase manipulators '
                    '(Druecker & Seifried), with simulation, replay and reports.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f'{__name__}.{name}').register(sub)
    return parser


def given_flags(parser: argparse.ArgumentParser, argv) -> set:
    """The destinations of the options given on the command line (not defaulted): the
    parse again with every default suppressed. A flag that the request does not use
    can then be refused instead of ignored."""
    saved = []

    def suppress(p):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sp in a.choices.values():
                    suppress(sp)
            elif a.option_strings and a.dest != 'help':
                saved.append((a, a.default))
                a.default = argparse.SUPPRESS
    suppress(parser)
    try:
        ns = parser.parse_args(argv)
    finally:
        for a, d in saved:
            a.default = d
    flags = {a.dest for a, _ in saved}
    return {k for k in vars(ns) if k in flags}


#: the path arguments of the commands (argparse dest -> what the user typed)
_PATHS = {'file': 'FILE', 'out': '--out', 'input': '--input', 'plot': '--plot',
          'trajectory_file': '--trajectory-file'}


def _refuse_empty_paths(args) -> None:
    """ParameterError for a path given as '' (and a --topics list given empty): it was
    taken as not given (--trajectory-file '' solved the default motion, --plot '' wrote
    nothing, repair --out '' the default file, report '' named '.'; a review)."""
    from ..errors import ParameterError
    for dest, flag in _PATHS.items():
        value = getattr(args, dest, None)
        if isinstance(value, str) and not value.strip():
            raise ParameterError(f'{flag} must name a file or folder, got an empty string')
    if getattr(args, 'topics', None) == []:
        raise ParameterError('--topics must name at least one topic (leave it out for all)')


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.given = given_flags(parser, argv)
    try:
        _refuse_empty_paths(args)
        if getattr(args, 'plot', None):
            # every command's --plot folder, before its work (a traceback after it before)
            from ..results import check_folder_writable
            check_folder_writable(args.plot, '--plot')
        return int(args.func(args) or 0)
    except StableInvError as exc:
        print(f'stableinv {args.command}: error: {exc}', file=sys.stderr)
        if getattr(args, 'json', False):
            # a --json caller reads stdout: the failure as JSON too (it was empty)
            print(json.dumps({'error': str(exc), 'error_type': type(exc).__name__,
                              'exit_code': exc.exit_code}))
        return exc.exit_code
    except KeyboardInterrupt:
        print(f'stableinv {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
