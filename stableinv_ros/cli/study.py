"""``stableinv study NAME``: the paper's convergence studies."""
from __future__ import annotations

import json
import math
import sys

from .. import params as P
from ._arm import (TRAJECTORY_FLAGS, add_arm_arguments, add_trajectory_arguments, arm_values,
                   refuse_given, trajectory_values)
from .progress import Progress

STUDIES = ('two-arm-convergence', 'robustness')


def register(sub):
    p = sub.add_parser('study', help="convergence (paper Fig. 5) and robustness studies",
                       description='two-arm-convergence: approximated vs original boundary '
                                   'conditions for growing pre/post-actuation dT; prints the '
                                   'error inside [t0, tf] and its fitted decay rate next to the '
                                   'computed zero-dynamics eigenvalues. robustness: stable '
                                   'inversion (4 and 10 elements), the rigid input and the '
                                   'rigid input through ZV, ZVD and EI shapers, all designed '
                                   'on the nominal ANCF arm (the arm flags) and simulated on a '
                                   '10-element plant whose first bending frequency or payload '
                                   'is off (README "Robustness").')
    p.add_argument('name', choices=STUDIES)
    p.add_argument('--dT', type=float, nargs='+',
                   default=[0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5],
                   help='two-arm-convergence: pre/post-actuation times to compare [s]')
    P.add_cli_arguments(p, ('step',))
    add_arm_arguments(p, models=('ancf',))
    add_trajectory_arguments(p)
    g = p.add_argument_group('robustness')
    g.add_argument('--ratios', type=float, nargs='*', default=None, metavar='R',
                   help='plant f1 / nominal f1 (E scaled by R^2); default 0.7 ... 1.3')
    g.add_argument('--payload-changes', type=float, nargs='*', default=None, metavar='C',
                   dest='payload_changes',
                   help='relative tip-mass changes; default -0.5 ... 0.5 (nominal without '
                        'payload: 0.5 beam masses)')
    g.add_argument('--plant-elements', type=int, default=10, dest='plant_elements',
                   help='elements of the simulated plant (default 10)')
    g.add_argument('--methods', nargs='+', default=None, metavar='M',
                   help='subset of SI4 SI10 rigid ZV ZVD EI (default all)')
    p.add_argument('--json', action='store_true', help='robustness: print the study as JSON')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.set_defaults(func=run)


def run(args) -> int:
    if args.name == 'robustness':
        return run_robustness(args)
    from ..errors import ParameterError
    from ..inversion.studies import approximation_study
    from ..models.two_arm import TwoArm
    from ..trajectories import RestToRest

    # the paper's study: the two-link arm of Tab. 2 and a rest-to-rest motion
    refuse_given(args, [*P.ARM_NAMES, 'ratios', 'payload_changes', 'plant_elements',
                        'methods', 'json'] + [n for n in TRAJECTORY_FLAGS if n not in
                                             ('z_start_deg', 'z_end_deg', 'duration')],
                 'not a setting of two-arm-convergence (the paper\'s two-link arm, '
                 'rest to rest; --dT, --step, --z-start-deg, --z-end-deg, --duration, --plot)')
    pre = P.get('pre')
    for v in args.dT:        # pre's range, named as the flag (it said 'pre must be ...')
        if not (math.isfinite(v) and 0.0 <= v <= pre.max):
            raise ParameterError(f'--dT values must be >= 0 and <= {pre.max:g} s, got {v}')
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


def run_robustness(args) -> int:
    from ..robustness import FREQUENCY_RATIOS, METHODS, PAYLOAD_CHANGES, robustness_study

    refuse_given(args, ('dT', 'elements'), 'not a setting of robustness (its stable inversions '
                 'are SI4 and SI10, 4 and 10 elements; --dT is two-arm-convergence\'s)')

    values = {**arm_values(args, 'ancf'), 'step': P.get('step').check(args.step)}
    traj, samples = trajectory_values(args)
    values.update(traj)
    ratios = FREQUENCY_RATIOS if args.ratios is None else tuple(args.ratios)
    changes = PAYLOAD_CHANGES if args.payload_changes is None else tuple(args.payload_changes)
    keep = [('frequency', 1.0), ('frequency', 1.2)] if args.plot else []
    prog = Progress('study robustness')
    try:
        study = robustness_study(values, ratios=ratios, payload_changes=changes,
                                 plant_elements=args.plant_elements,
                                 methods=tuple(args.methods or METHODS), samples=samples,
                                 keep_traces=keep, progress=prog)
    finally:
        prog.close()
    if args.json:
        print(json.dumps(study.as_dict()))
    else:
        print(study.format())
    if args.plot:
        from ..plots.robustness import sensitivity_figures, time_figures
        for path in sensitivity_figures(study, args.plot) + time_figures(study, args.plot):
            print(f'  plot {path}', file=sys.stderr)
    return 0
