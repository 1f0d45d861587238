"""Planar ANCF flexible manipulator (paper Sec. 4.1): element, mesh, modes, statics."""
from .manipulator import MAX_ELEMENTS, AncfManipulator
from .modes import Modes, held_modes
from .statics import static_tip_load, tip_deflection

__all__ = ['MAX_ELEMENTS', 'AncfManipulator', 'Modes', 'held_modes', 'static_tip_load',
           'tip_deflection']
