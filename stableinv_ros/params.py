"""Every user-facing parameter, declared once.

The same table feeds the CLI flags (``add_cli_arguments``), the ROS 2 parameter
descriptors of the nodes (``stableinv_ros.nodes``), and validation (``validate``),
so a default or a range can never disagree between them. SI units inside;
angles at this edge carry a ``_deg`` suffix.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError


@dataclass(frozen=True)
class Param:
    """One parameter: name (snake_case), type, default, unit, range, help, group."""

    name: str
    type: type
    default: object
    unit: str = ''
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    help: str = ''
    group: str = 'problem'
    #: True where the lower bound itself is not allowed
    min_exclusive: bool = False

    @property
    def flag(self) -> str:
        return '--' + self.name.replace('_', '-')

    def range_text(self) -> str:
        if self.choices:
            return 'one of ' + ', '.join(map(str, self.choices))
        lo = '' if self.min is None else (('> ' if self.min_exclusive else '>= ') + f'{self.min:g}')
        hi = '' if self.max is None else f'<= {self.max:g}'
        return ' and '.join(x for x in (lo, hi) if x) or 'any value'

    def check(self, value):
        """Return ``value`` converted to ``type``; raise ParameterError naming the range."""
        unit = f' {self.unit}' if self.unit else ''
        if self.type is bool:
            if isinstance(value, bool):
                return value
            raise ParameterError(f'{self.name} must be true or false, got {value!r}')
        try:
            if self.type is int and isinstance(value, float) and not value.is_integer():
                raise ValueError
            if isinstance(value, bool):
                raise ValueError
            v = self.type(value)
        except (TypeError, ValueError):
            raise ParameterError(f'{self.name} must be of type {self.type.__name__} '
                                 f'({self.range_text()}{unit}), got {value!r}') from None
        if self.choices is not None:
            if v not in self.choices:
                raise ParameterError(f'{self.name} must be {self.range_text()}, got {v!r}')
            return v
        if self.type in (int, float):
            bad = not math.isfinite(v)
            if self.min is not None:
                bad |= v <= self.min if self.min_exclusive else v < self.min
            if self.max is not None:
                bad |= v > self.max
            if bad:
                raise ParameterError(f'{self.name} must be {self.range_text()}{unit}, got {v!r}')
        return v


_P = Param
PARAMS: tuple[Param, ...] = (
    # -- what to invert -------------------------------------------------------
    _P('model', str, 'ancf', choices=('ancf', 'two_arm'), group='model',
       help='multibody model'),
    _P('elements', int, 4, '', 1, 200, help='number of ANCF elements of the inverse model',
       group='model'),
    # -- desired output (paper Sec. 3.3: 0 -> 30 deg in 1 s) ----------------
    _P('z_start_deg', float, 0.0, 'deg', -180.0, 180.0, help='output at t0'),
    _P('z_end_deg', float, 30.0, 'deg', -180.0, 180.0, help='output at tf'),
    _P('duration', float, 1.0, 's', 0.0, 100.0, min_exclusive=True,
       help='tf - t0 of the desired transition'),
    # -- boundary value problem -------------------------------------------------
    _P('bc', str, 'approx', choices=('approx', 'original'),
       help="boundary conditions: 'approx' pins selected states to the equilibrium "
            "(paper eqs. 25-26); 'original' uses the zero-dynamics eigenspaces (eqs. 21-22)"),
    _P('pre', float, -1.0, 's', -1.0, 20.0,
       help='pre-actuation t0 - T0; -1 = automatic from the zero-dynamics eigenvalues'),
    _P('post', float, -1.0, 's', -1.0, 20.0,
       help='post-actuation Tf - tf; -1 = automatic from the zero-dynamics eigenvalues'),
    _P('step', float, 0.01, 's', 1e-4, 0.2, help='Simpson step size h'),
    _P('tol', float, 1e-10, '', 1e-14, 1e-2, min_exclusive=True,
       help='Newton tolerance on the scaled residual and step'),
    _P('max_iter', int, 30, '', 1, 500, help='maximum Newton iterations'),
    _P('u_max', float, 0.0, 'rad/s or N m', 0.0, 1e6,
       help='actuator limit on |u_ffw| (velocity for the ANCF joint, torque for the '
            'two-link arm); 0 = no limit'),
)

BY_NAME = {p.name: p for p in PARAMS}


def get(name: str) -> Param:
    return BY_NAME[name]


def validate(values: dict) -> dict:
    """Check every known key of ``values``; unknown keys are an error."""
    out = {}
    for k, v in values.items():
        if k not in BY_NAME:
            raise ParameterError(f'unknown parameter {k!r}; known: {", ".join(BY_NAME)}')
        out[k] = BY_NAME[k].check(v)
    return out


def defaults(names=None) -> dict:
    return {p.name: p.default for p in PARAMS if names is None or p.name in names}


def add_cli_arguments(parser, names, overrides=None):
    """Add ``--flag`` options for ``names`` to an argparse parser.

    ``overrides`` maps a name to a different default for this command (e.g. the
    two-link arm's automatic horizon is fine, but ``--elements`` defaults differ).
    """
    overrides = overrides or {}
    for name in names:
        p = BY_NAME[name]
        default = overrides.get(name, p.default)
        unit = f' [{p.unit}]' if p.unit else ''
        kw = dict(default=default, dest=name,
                  help=f'{p.help}{unit}; {p.range_text()} (default {default})')
        if p.choices:
            kw['choices'] = p.choices
        parser.add_argument(p.flag, type=p.type, **kw)
