"""Shared CLI flags: the arm's physical parameters and the desired output.

``solve``, ``simulate`` and ``modes`` take the same flags, named after
``params.py`` (``--youngs-modulus``, ``--tip-mass``, ``--waypoints-deg`` ...), so
the inverse model of ``solve`` and the plant of ``simulate`` are set the same way
and independently.
"""
from __future__ import annotations

from .. import params as P
from ..errors import ParameterError

GROUPS = {'ancf': 'ANCF arm (paper Tab. 3; ancf only)',
          'two_arm': 'two-link arm (paper Tab. 2; two-arm only)',
          'gravity': 'gravity (both arms; 0 = horizontal plane)',
          'trajectory': 'desired output'}
#: the waypoint flags are None unless given, so that giving them selects 'waypoints'
_WAYPOINTS = ('waypoints_deg', 'segment_durations', 'dwell_times')


def add_arm_arguments(parser, elements_default=None, models=('ancf', 'two_arm'),
                      elements_help=None):
    """The physical parameters of ``models`` as flags, in argparse groups; ``elements_help``:
    what ``--elements`` sets in this command (default: the inverse model's mesh)."""
    names = [n for n in P.ARM_NAMES if any(n in P.ARM_PARAMS[m] for m in models)]
    over = {} if elements_default is None else {'elements': elements_default}
    if 'elements' in names:
        P.add_cli_arguments(parser, ('elements',), overrides=over,
                            helps={'elements': elements_help} if elements_help else None)
        names.remove('elements')
    P.add_cli_arguments(parser, names, group_titles=GROUPS)


def flag(name: str) -> str:
    """The command-line flag of a params.py name."""
    return '--' + name.replace('_', '-')


def refuse_given(args, names, why: str) -> None:
    """ParameterError where one of the flags ``names`` was given on the command line
    (``args.given``, set by ``cli.main``): it would be ignored (``why`` says why)."""
    given = sorted(n for n in names if n in getattr(args, 'given', ()))
    if given:
        raise ParameterError(f"{', '.join(flag(n) for n in given)}: {why}")


def arm_values(args, model: str) -> dict:
    """The arm flags of ``args`` for ``model`` ('ancf' | 'two_arm'), validated; a flag of
    the other arm refused (``solve two-arm --length 5`` solved the default arm)."""
    other = [n for n in P.ARM_NAMES if n not in P.ARM_PARAMS[model]]
    label = {'ancf': 'the ANCF arm (ancf)', 'two_arm': 'the two-link arm (two-arm)'}
    refuse_given(args, other, f'not a parameter of {label[model]}')
    values = {n: getattr(args, n) for n in P.ARM_PARAMS[model] if hasattr(args, n)}
    return {'model': model, **P.validate(values)}


def add_trajectory_arguments(parser):
    """--trajectory, the rest-to-rest, waypoint and sample flags."""
    P.add_cli_arguments(parser, P.TRAJECTORY_NAMES, group_titles=GROUPS,
                        overrides={n: None for n in _WAYPOINTS})
    group = next(g for g in parser._action_groups if g.title == GROUPS['trajectory'])
    group.add_argument('--trajectory-file', metavar='FILE', dest='trajectory_file',
                       help='samples of z_d(t): .npz (t [s] and z_deg [deg] or z [rad]) or '
                            '.csv (header t,z_deg or t,z); selects trajectory samples')


#: the flags of each kind of desired output
_KIND_FLAGS = {'rest_to_rest': ('z_start_deg', 'z_end_deg', 'duration'),
               'waypoints': _WAYPOINTS, 'samples': ('trajectory_file',)}
TRAJECTORY_FLAGS = ('trajectory',) + tuple(n for f in _KIND_FLAGS.values() for n in f)


def _check_trajectory_flags(args) -> None:
    """ParameterError where the desired-output flags given contradict each other (each
    was settled silently: '--trajectory waypoints' alone solved the default waypoints,
    --z-end-deg beside waypoints and a file beside waypoints were dropped)."""
    given = set(getattr(args, 'given', ()))
    if 'trajectory_file' not in given and getattr(args, 'trajectory_file', None):
        given.add('trajectory_file')          # set without cli.main (tests, the API)
    for n in _WAYPOINTS:
        if getattr(args, n, None) is not None:
            given.add(n)
    kinds = sorted(k for k, names in _KIND_FLAGS.items() if given & set(names))
    if len(kinds) > 1:
        used = [flag(n) for k in kinds for n in _KIND_FLAGS[k] if n in given]
        raise ParameterError(f"{', '.join(used)}: flags of different desired outputs "
                             f"({' and '.join(kinds)}); give those of one")
    if given & {'segment_durations', 'dwell_times'} and 'waypoints_deg' not in given:
        raise ParameterError('--segment-durations and --dwell-times belong to '
                             '--waypoints-deg: give the waypoints too')
    if 'trajectory' in given:
        kind = args.trajectory
        if kinds and kinds[0] != kind:
            used = [flag(n) for n in _KIND_FLAGS[kinds[0]] if n in given]
            raise ParameterError(f"--trajectory {kind} with {', '.join(used)}, flags of "
                                 f'{kinds[0]}: give those of one')
        if kind == 'waypoints' and 'waypoints_deg' not in given:
            raise ParameterError('--trajectory waypoints needs --waypoints-deg DEG DEG ...')


def trajectory_values(args):
    """(validated trajectory values, samples trajectory or None) from the flags.

    Giving --waypoints-deg selects 'waypoints' and --trajectory-file 'samples'
    unless --trajectory says otherwise.
    """
    _check_trajectory_flags(args)
    v = {n: getattr(args, n) for n in P.TRAJECTORY_NAMES}
    given = [n for n in _WAYPOINTS if v[n] is not None]
    for n in _WAYPOINTS:
        if v[n] is None:
            v[n] = list(P.get(n).default)
    kind = v['trajectory']
    path = getattr(args, 'trajectory_file', None)
    if kind == 'rest_to_rest':
        if path:
            kind = 'samples'
        elif given:
            kind = 'waypoints'
    v['trajectory'] = kind
    v = P.validate(v)
    samples = None
    if kind == 'samples':
        if not path:
            raise ParameterError('trajectory samples needs --trajectory-file FILE')
        from ..trajectories import SampledTrajectory
        samples = SampledTrajectory.from_file(path)
    return v, samples
