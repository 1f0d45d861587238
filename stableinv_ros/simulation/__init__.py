"""Forward simulation of any MultibodyModel (generalized-alpha, index 3).

``Simulator``: stateful stepping (the ROS plant node); ``simulate``: batch run to a
Result; ``InputSignal``: u(t) from samples ('simpson', 'linear', 'zoh').
"""
from .inputs import INTERPOLATIONS, InputSignal
from .integrator import Simulator, alpha_parameters, default_step, spectral_radius
from .simulate import simulate

__all__ = ['INTERPOLATIONS', 'InputSignal', 'Simulator', 'alpha_parameters', 'default_step',
           'simulate', 'spectral_radius']
