"""``make_model``: the one place where parameter values become a model.

Every entry point (the CLI's solve, simulate and modes, the solver and plant
nodes, the studies) builds its arm here from the names of ``params.py``, so a
parameter means the same thing everywhere. SI units inside; the only angle,
``gravity_angle_deg``, is converted here.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

from .. import params as P
from ..errors import ParameterError


def gravity_direction(angle_deg: float) -> tuple:
    """Unit vector (cos a, sin a) of gravity in the plane of motion."""
    a = math.radians(P.finite_number('gravity_angle_deg', angle_deg, 'deg'))
    return (math.cos(a), math.sin(a))


def _check_mapping(values):
    if not isinstance(values, Mapping):
        raise ParameterError('the parameter values must be a dict of params.py names '
                             f"(e.g. {{'model': 'ancf', 'elements': 4}}), got {values!r}")


def model_params(values: dict, model: str | None = None) -> dict:
    """The validated physical parameters of ``model`` (default values['model']), with
    defaults for those not given. A key that is no ``params.py`` name is refused."""
    _check_mapping(values)
    unknown = [k for k in values if k not in P.BY_NAME]
    if unknown:
        P.validate({unknown[0]: values[unknown[0]]})    # its message lists the known names
    name = model or values.get('model', P.get('model').default)
    P.get('model').check(name)
    names = P.ARM_PARAMS[name]
    v = P.defaults(names)
    v.update(P.validate({k: values[k] for k in names if k in values}))
    return v


def make_model(values: dict, model: str | None = None):
    """The arm named by ``model`` (default values['model']) with the parameters in ``values``.

    ``values`` uses the ``params.py`` names (elements, length, youngs_modulus,
    tip_mass, link1_length, gravity, ...); keys of the other model and of the
    problem are ignored, missing ones take their defaults, and a key that is no
    ``params.py`` name at all (a typo such as 'youngs_modulos') is refused. Raises
    ParameterError naming the parameter and its range.
    """
    _check_mapping(values)
    name = model or values.get('model', P.get('model').default)
    v = model_params(values, name)
    g = dict(gravity=v['gravity'], gravity_direction=gravity_direction(v['gravity_angle_deg']))
    if name == 'two_arm':
        from .two_arm import TwoArm
        return TwoArm(L1=v['link1_length'], L2=v['link2_length'], m1=v['link1_mass'],
                      m2=v['link2_mass'], k=v['joint_stiffness'], d=v['joint_damping'], **g)
    if name == 'ancf':
        from .ancf.manipulator import AncfManipulator
        if v['height'] > v['length']:
            raise ParameterError(f"height must be <= length ({v['length']:g} m) for a beam "
                                 f"element, got {v['height']:g} m")
        return AncfManipulator(elements=v['elements'], length=v['length'], height=v['height'],
                               thickness=v['thickness'], E=v['youngs_modulus'],
                               rho=v['density'], alpha_M=v['rayleigh_alpha'],
                               beta_K=v['rayleigh_beta'], tip_mass=v['tip_mass'],
                               tip_inertia=v['tip_inertia'], **g)
    raise ParameterError(f"model must be 'ancf' or 'two_arm', got {name!r}")


def params_of(model) -> dict:
    """The ``params.py`` values that rebuild ``model`` with ``make_model`` (inverse of it)."""
    from .base import MultibodyModel
    if not isinstance(model, MultibodyModel):
        raise ParameterError(f'model must be a model (AncfManipulator or TwoArm), got {model!r}')
    d = model.describe()
    gx, gy = d['gravity_direction']
    g = {'gravity': d['gravity'], 'gravity_angle_deg': math.degrees(math.atan2(gy, gx))}
    if d['name'] == 'two_arm':
        return {'model': 'two_arm', 'link1_length': d['L1'], 'link2_length': d['L2'],
                'link1_mass': d['m1'], 'link2_mass': d['m2'], 'joint_stiffness': d['k'],
                'joint_damping': d['d'], **g}
    return {'model': 'ancf', 'elements': d['elements'], 'length': d['length'],
            'height': d['height'], 'thickness': d['thickness'], 'youngs_modulus': d['E'],
            'density': d['rho'], 'rayleigh_alpha': d['alpha_M'], 'rayleigh_beta': d['beta_K'],
            'tip_mass': d['tip_mass'], 'tip_inertia': d['tip_inertia'], **g}
