"""Every user-facing parameter, declared once.

The same table feeds the CLI flags (``add_cli_arguments``), the ROS 2 parameter
descriptors of the nodes (``stableinv_ros.nodes``), and validation (``validate``),
so a default or a range can never disagree between them. SI units inside;
angles at this edge carry a ``_deg`` suffix.
"""
from __future__ import annotations

import inspect
import math
import numbers
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError


def finite_number(name: str, value, unit: str = '') -> float:
    """``value`` as one finite float (a bool is no number); ParameterError naming
    ``name`` otherwise. The scalar check of the API functions outside this table."""
    u = f' [{unit}]' if unit else ''
    try:
        if isinstance(value, bool):
            raise TypeError
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} must be a number{u}, got {value!r}') from None
    if not math.isfinite(v):
        raise ParameterError(f'{name} must be finite{u}, got {value!r}')
    return v


def real_array(name: str, value, unit: str = '') -> np.ndarray:
    """``value`` as a float array; ParameterError naming ``name`` for strings, objects,
    ragged lists, bools or complex numbers (numpy would drop an imaginary part with a
    warning only, and take True as 1). The array check of the API functions."""
    try:
        a = np.asarray(value)
    except ValueError:          # a ragged list
        a = np.asarray(None)
    if a.dtype.kind not in 'iuf':
        # one line: an array's repr is many (a complex file's ran to 34 lines)
        shown = (f'{a.size} values of dtype {a.dtype}' if a.ndim and a.size > 3
                 else f'{value!r} ({a.dtype})')
        u = f' [{unit}]' if unit else ''
        raise ParameterError(f'{name} must be real numbers{u}, got {shown}')
    return a.astype(float, copy=False)


def whole_number(name: str, value, lo: int, hi: int | None = None) -> int:
    """``value`` as an int in [lo, hi] (a bool or a float is none); ParameterError
    naming ``name`` and the range otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) \
            or value < lo or (hi is not None and value > hi):
        rng = f'>= {lo}' + ('' if hi is None else f' and <= {hi}')
        raise ParameterError(f'{name} must be an integer {rng}, got {value!r}')
    return int(value)


def check_progress(progress) -> None:
    """``progress``: None or a callable taking (stage: str, fraction: float), as the
    long-running API functions call it; ParameterError otherwise (a callable of no
    arguments failed only at its first call, inside the work)."""
    if progress is None:
        return
    if not callable(progress):
        raise ParameterError(f'progress must be a callable progress(stage, fraction) or None, '
                             f'got {progress!r}')
    try:
        inspect.signature(progress).bind('setup', 0.0)
    except TypeError:
        raise ParameterError(f'progress must take two arguments (stage: str, fraction: '
                             f'float), got {progress!r}') from None
    except ValueError:      # no signature to read (some builtins): called as it is
        pass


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
    #: for ``type is list``: the type of each item (float lists carry min/max per item)
    item: type = str
    #: for lists: (fewest, most) items
    length: tuple = (0, 10000)
    #: a value outside [min, max] that means 'automatic' (pre/post: -1)
    automatic: float | None = None

    @property
    def flag(self) -> str:
        return '--' + self.name.replace('_', '-')

    def range_text(self) -> str:
        if self.choices:
            return 'one of ' + ', '.join(map(str, self.choices))
        if self.type is list and self.item is not str:
            return (f'{self.length[0]} to {self.length[1]} items, each '
                    + Param(self.name, self.item, None, min=self.min, max=self.max,
                            min_exclusive=self.min_exclusive).range_text())
        lo = '' if self.min is None else (('> ' if self.min_exclusive else '>= ') + f'{self.min:g}')
        hi = '' if self.max is None else f'<= {self.max:g}'
        text = ' and '.join(x for x in (lo, hi) if x) or 'any value'
        return text if self.automatic is None else f'{self.automatic:g} (automatic) or {text}'

    def check(self, value):
        """Return ``value`` converted to ``type``; raise ParameterError naming the range."""
        unit = f' {self.unit}' if self.unit else ''
        if self.type is list:
            return self._check_list(value, unit)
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
            if self.automatic is not None and v == self.automatic:
                return v
            bad = not math.isfinite(v)
            if self.min is not None:
                bad |= v <= self.min if self.min_exclusive else v < self.min
            if self.max is not None:
                bad |= v > self.max
            if bad:
                raise ParameterError(f'{self.name} must be {self.range_text()}{unit}, got {v!r}')
        return v


    def _check_list(self, value, unit):
        """A list of ``item``: its length in ``length``, each item in [min, max]."""
        lo, hi = self.length
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise ParameterError(f'{self.name} must be a list of {self.item.__name__} '
                                 f'({lo} to {hi} items), got {value!r}')
        items = list(value)
        if not lo <= len(items) <= hi:
            raise ParameterError(f'{self.name} must have {lo} to {hi} items, got {len(items)}')
        if self.item is str:
            if not all(isinstance(v, str) for v in items):
                raise ParameterError(f'{self.name} must be a list of strings, got {value!r}')
            return items
        one = Param(self.name, self.item, None, self.unit, self.min, self.max,
                    min_exclusive=self.min_exclusive)
        out = []
        for i, v in enumerate(items):
            try:
                out.append(one.check(v))
            except ParameterError as exc:
                raise ParameterError(f'{self.name}[{i}]: {exc}') from None
        return out


_P = Param
PARAMS: tuple[Param, ...] = (
    # -- what to invert -------------------------------------------------------
    _P('model', str, 'ancf', choices=('ancf', 'two_arm'), group='model',
       help='multibody model'),
    _P('elements', int, 4, '', 1, 200, help='number of ANCF elements of the inverse model',
       group='model'),
    # -- the ANCF arm (paper Tab. 3) -----------------------------------------
    _P('length', float, 1.0, 'm', 0.0, 100.0, min_exclusive=True, group='ancf',
       help='beam length L'),
    _P('height', float, 0.09, 'm', 0.0, 10.0, min_exclusive=True, group='ancf',
       help='cross-section extent in the plane of motion (<= length)'),
    _P('thickness', float, 0.09, 'm', 0.0, 10.0, min_exclusive=True, group='ancf',
       help='cross-section extent out of the plane'),
    _P('youngs_modulus', float, 1.2e7, 'Pa', 0.0, 1e13, min_exclusive=True, group='ancf',
       help="Young's modulus E (G = E/2, nu = 0)"),
    _P('density', float, 910.0, 'kg/m^3', 0.0, 1e5, min_exclusive=True, group='ancf',
       help='mass density rho'),
    _P('rayleigh_alpha', float, 0.0, '1/s', 0.0, 1e3, group='ancf',
       help='mass-proportional Rayleigh damping alpha (D = alpha M + beta K_t)'),
    _P('rayleigh_beta', float, 0.0, 's', 0.0, 1.0, group='ancf',
       help='stiffness-proportional Rayleigh damping beta'),
    _P('tip_mass', float, 0.0, 'kg', 0.0, 1e4, group='ancf',
       help='payload mass rigidly attached at the tip'),
    _P('tip_inertia', float, 0.0, 'kg m^2', 0.0, 1e4, group='ancf',
       help='payload moment of inertia about the tip (acts on the tip cross-section)'),
    # -- the two-link arm (paper Tab. 2) ---------------------------------------
    _P('link1_length', float, 0.5, 'm', 0.0, 100.0, min_exclusive=True, group='two_arm',
       help='two-link arm: length L1 of the actuated link'),
    _P('link2_length', float, 0.5, 'm', 0.0, 100.0, min_exclusive=True, group='two_arm',
       help='two-link arm: length L2 of the passive link'),
    _P('link1_mass', float, 0.05, 'kg', 0.0, 1e4, min_exclusive=True, group='two_arm',
       help='two-link arm: mass m1 of link 1'),
    _P('link2_mass', float, 0.05, 'kg', 0.0, 1e4, min_exclusive=True, group='two_arm',
       help='two-link arm: mass m2 of link 2'),
    _P('joint_stiffness', float, 0.5, 'N m/rad', 0.0, 1e6, min_exclusive=True,
       group='two_arm', help='two-link arm: spring stiffness k of the passive joint'),
    _P('joint_damping', float, 2.5e-5, 'N m s/rad', 0.0, 1e4, group='two_arm',
       help='two-link arm: damping d of the passive joint'),
    # -- gravity (both arms; 0 = horizontal plane, the paper's case) -------------
    _P('gravity', float, 0.0, 'm/s^2', 0.0, 100.0, group='gravity',
       help='magnitude of gravity in the plane of motion; 0 = horizontal plane'),
    _P('gravity_angle_deg', float, -90.0, 'deg', -180.0, 180.0, group='gravity',
       help='direction of gravity in the plane, from the x axis (-90 = along -y)'),
    # -- desired output (paper Sec. 3.3: 0 -> 30 deg in 1 s) ----------------
    _P('trajectory', str, 'rest_to_rest', choices=('rest_to_rest', 'waypoints', 'samples'),
       group='trajectory',
       help="desired output: 'rest_to_rest' (7th-order polynomial z_start_deg -> z_end_deg "
            "in duration), 'waypoints' (waypoints_deg, segment_durations, dwell_times) or "
            "'samples' (a file on the CLI, ~/desired_output on the solver node)"),
    _P('z_start_deg', float, 0.0, 'deg', -180.0, 180.0, help='output at t0',
       group='trajectory'),
    _P('z_end_deg', float, 30.0, 'deg', -180.0, 180.0, help='output at tf',
       group='trajectory'),
    _P('duration', float, 1.0, 's', 0.0, 100.0, min_exclusive=True, group='trajectory',
       help='tf - t0 of the desired transition'),
    _P('waypoints_deg', list, (0.0, 30.0), 'deg', -180.0, 180.0, item=float, length=(2, 100),
       group='trajectory', help='waypoints: output values, rest to rest through each'),
    _P('segment_durations', list, (1.0,), 's', 0.0, 100.0, min_exclusive=True, item=float,
       length=(1, 99), group='trajectory',
       help='waypoints: duration of each segment (one per pair of waypoints)'),
    _P('dwell_times', list, (0.0,), 's', 0.0, 100.0, item=float, length=(1, 98),
       group='trajectory',
       help='waypoints: rest at each interior waypoint (one value: the same at all)'),
    # -- boundary value problem -------------------------------------------------
    _P('bc', str, 'approx', choices=('approx', 'original'),
       help="boundary conditions: 'approx' pins selected states to the equilibrium "
            "(paper eqs. 25-26); 'original' uses the zero-dynamics eigenspaces (eqs. 21-22)"),
    # -1 exactly, not any negative value: -0.5 was taken as 'automatic' too
    _P('pre', float, -1.0, 's', 0.0, 20.0, automatic=-1.0,
       help='pre-actuation t0 - T0; -1 = automatic from the zero-dynamics eigenvalues'),
    _P('post', float, -1.0, 's', 0.0, 20.0, automatic=-1.0,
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


def add_cli_arguments(parser, names, overrides=None, group_titles=None, helps=None):
    """Add ``--flag`` options for ``names`` to an argparse parser.

    ``overrides`` maps a name to a different default for this command (e.g. the
    two-link arm's automatic horizon is fine, but ``--elements`` defaults differ).
    ``group_titles`` maps a ``Param.group`` to the title of an argparse group.
    ``helps`` maps a name to its help text in this command (``simulate --elements`` is
    the plant's mesh, not the inverse model's).
    """
    overrides = overrides or {}
    helps = helps or {}
    groups = {}
    for name in names:
        p = BY_NAME[name]
        default = overrides.get(name, p.default)
        unit = f' [{p.unit}]' if p.unit else ''
        shown = p.default if default is None else default
        kw = dict(default=default, dest=name,
                  help=f'{helps.get(name, p.help)}{unit}; {p.range_text()} (default {shown})')
        if p.choices:
            kw['choices'] = p.choices
        target = parser
        if group_titles and p.group in group_titles:
            if p.group not in groups:
                groups[p.group] = parser.add_argument_group(group_titles[p.group])
            target = groups[p.group]
        if p.type is list:
            kw['help'] = f'{p.help}{unit}; {p.range_text()} (default ' \
                         + ' '.join(f'{x:g}' for x in shown) + ')'
            target.add_argument(p.flag, type=p.item, nargs='+', metavar=p.unit.upper() or 'X',
                                **kw)
            continue
        target.add_argument(p.flag, type=p.type, **kw)


#: names of the physical parameters of each model (``make_model``)
ARM_PARAMS = {
    'ancf': ('elements', 'length', 'height', 'thickness', 'youngs_modulus', 'density',
             'rayleigh_alpha', 'rayleigh_beta', 'tip_mass', 'tip_inertia', 'gravity',
             'gravity_angle_deg'),
    'two_arm': ('link1_length', 'link2_length', 'link1_mass', 'link2_mass',
                'joint_stiffness', 'joint_damping', 'gravity', 'gravity_angle_deg'),
}
#: every physical parameter of either model, in table order
ARM_NAMES = tuple(p.name for p in PARAMS
                  if any(p.name in names for names in ARM_PARAMS.values()))
TRAJECTORY_NAMES = tuple(p.name for p in PARAMS if p.group == 'trajectory')
