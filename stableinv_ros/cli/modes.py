"""``stableinv modes ancf``: eigenfrequencies of the held arm (actuator locked, u = 0)."""
from __future__ import annotations

import json

from ..errors import ParameterError
from ._arm import add_arm_arguments, arm_values


def register(sub):
    p = sub.add_parser('modes', help='linear modes of the ANCF arm with the actuator held',
                       description='Eigenfrequencies [Hz] of the ANCF manipulator linearised at '
                                   'its rest (the straight beam; under gravity the sagged rest '
                                   'with the tip at 0, prestressed by its own weight) with r(0) '
                                   'pinned and gamma fixed (u = 0), each labelled bending / '
                                   'axial / thickness by its shape.')
    p.add_argument('model', choices=('ancf',), help='the ANCF manipulator (paper Sec. 4)')
    add_arm_arguments(p, elements_default=10, elements_help='number of ANCF elements of the held arm', models=('ancf',))
    p.add_argument('--count', type=int, default=10,
                   help='number of lowest modes to print (default 10; 0 = all)')
    p.add_argument('--json', action='store_true',
                   help='print {"frequencies_hz": [...], "kinds": [...]}')
    p.set_defaults(func=run)


def run(args) -> int:
    from ..models.ancf.modes import held_modes
    from ..models.factory import make_model

    model = make_model(arm_values(args, 'ancf'))
    N = model.N
    if args.count < 0:
        raise ParameterError(f'count must be >= 0, got {args.count}')
    modes = held_modes(model, count=args.count or None)
    if args.json:
        print(json.dumps({'frequencies_hz': [float(f) for f in modes.frequencies_hz],
                          'kinds': list(modes.kinds)}))
        return 0
    payload = (f', tip mass {model.tip_mass:g} kg, tip inertia {model.tip_inertia:g} kg m^2'
               if model.tip_mass or model.tip_inertia else '')
    rest = (f', linearised at the rest under gravity {model.gravity:g} m/s^2'
            if model.gravity else '')
    print(f'ANCF arm, {N} elements{payload}{rest}, actuator held (r(0) pinned, gamma fixed):')
    print(f'{"mode":>5} {"f [Hz]":>14}  kind')
    for i, (f, k) in enumerate(zip(modes.frequencies_hz, modes.kinds), 1):
        print(f'{i:>5} {f:>14.5f}  {k}')
    return 0
