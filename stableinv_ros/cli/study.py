"""``stableinv study NAME``: the paper's convergence studies."""
from __future__ import annotations

import sys

from .. import params as P
from .progress import Progress

STUDIES = ('two-arm-convergence',)


def register(sub):
    p = sub.add_parser('study', help="convergence studies (paper Fig. 5)",
                       description='two-arm-convergence: approximated vs original boundary '
                                   'conditions for growing pre/post-actuation dT; prints the '
                                   'error inside [t0, tf] and its fitted decay rate next to the '
                                   'computed zero-dynamics eigenvalues.')
    p.add_argument('name', choices=STUDIES)
    p.add_argument('--dT', type=float, nargs='+',
                   default=[0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5],
                   help='pre/post-actuation times to compare [s]')
    P.add_cli_arguments(p, ('step', 'z_start_deg', 'z_end_deg', 'duration'))
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import ParameterError
    from ..inversion.studies import approximation_study
    from ..models.two_arm import TwoArm
    from ..trajectories import RestToRest

    for v in args.dT:
        P.get('pre').check(v)
        if v < 0:
            raise ParameterError(f'--dT values must be >= 0 s, got {v}')
    if len([v for v in args.dT if 0.05 <= v <= 0.3]) < 2:
        raise ParameterError('--dT needs at least two values in [0.05, 0.3] s for the rate fit')
    P.validate({'step': args.step, 'z_start_deg': args.z_start_deg,
                'z_end_deg': args.z_end_deg, 'duration': args.duration})
    z_d = RestToRest.from_degrees(args.z_start_deg, args.z_end_deg, args.duration)
    prog = Progress('study two-arm-convergence')
    try:
        study = approximation_study(TwoArm(), z_d, dTs=sorted(args.dT), step=args.step,
                                    progress=prog)
    finally:
        prog.close()
    print(study.table())
    if args.plot:
        from ..plots.two_arm import convergence_figures
        for path in convergence_figures(study, args.plot):
            print(f'  plot {path}', file=sys.stderr)
    return 0
