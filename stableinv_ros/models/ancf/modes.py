"""Linear modes of the held manipulator (actuator locked, u = 0).

Linearised at the rest of the held arm: without gravity the straight undeformed beam
(zero stress, so the tangent stiffness is the linear stiffness K0 = -dQ/de and the
reactions add nothing); under gravity the static equilibrium with the tip at ``angle``
(``AncfManipulator.static_state``), whose tangent stiffness holds the prestress of the
beam's own weight (tension hanging, compression standing) and the holding torque's
term -d(B tau)/de. With the joint
r(0) = 0 (paper eq. 36) and the actuated coordinate gamma fixed (paper eq. 37 with
u = 0). The constraints are removed by a null-space basis Z of their Jacobian:

    (Z^T K0 Z) x = omega^2 (Z^T M Z) x,   phi = Z x.

Modes are told apart by their shape, not their order (the first axial mode lies
between bending modes 2 and 3, numerics.md Sec. 3): M = m (x) I2 decouples the
kinetic energy of a mode exactly into the along-beam (t) and transverse (n)
components of positions/r_x slopes and of r_y slopes. 'axial' = positions/r_x
along the beam dominate, 'thickness' = r_y across the beam (stretch of the cross
section) dominates, 'bending' (with shear) otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ...errors import ParameterError
from ...params import finite_number, whole_number
from .manipulator import AncfManipulator


@dataclass
class Modes:
    """Eigenfrequencies [Hz] (ascending), labels, and mode shapes (n, n_modes)."""

    frequencies_hz: np.ndarray
    kinds: list
    shapes: np.ndarray


def held_constraint_jacobian(model: AncfManipulator, q):
    """[dc/dq; dGamma/dq] at q (n,) -> (nc + m, n): the locked-actuator constraints."""
    C = model.constraint_jacobian(q[None])[0]
    dG = model.actuated_coordinate(q[None])[1][0]
    return np.vstack([C, dG])


def classify(model: AncfManipulator, phi, angle=0.0):
    """Label mode shapes phi (n, k) by kinetic-energy share; returns a list of k labels."""
    c, s = np.cos(angle), np.sin(angle)
    P = phi.reshape(model.N + 1, 3, 2, -1)                  # node, vector (r, r_x, r_y), xy
    t = c * P[:, :, 0] + s * P[:, :, 1]                      # along the straight beam
    nrm = -s * P[:, :, 0] + c * P[:, :, 1]                   # across it
    M1 = model.M[0::2, 0::2]                                 # scalar mass over (node, vector)

    def energy(x, sel):
        y = np.zeros_like(x)
        y[:, sel] = x[:, sel]
        y = y.reshape(-1, x.shape[-1])
        return np.einsum('ik,ij,jk->k', y, M1, y)

    axial = energy(t, [0, 1])
    bend = energy(nrm, [0, 1]) + energy(t, [2])
    thick = energy(nrm, [2])
    labels = []
    for a, b, th in zip(axial, bend, thick):
        labels.append('axial' if a >= max(b, th) else ('thickness' if th > b else 'bending'))
    return labels


def held_modes(model: AncfManipulator, angle=0.0, count=None):
    """Eigen-analysis of the held arm linearised at its rest at ``angle`` (module
    docstring): the straight beam at that joint angle, or under gravity the sagged rest
    with its tip at ``angle``. Before, the straight beam under gravity too: the
    frequencies did not change with gravity (a README walkthrough; a beam standing
    beyond its self-weight buckling load still had its f1).

    Returns Modes with the lowest ``count`` modes (all n - 3 when None).
    """
    if not isinstance(model, AncfManipulator):
        raise ParameterError(f'held_modes analyses the ANCF arm, got {model!r}')
    if count is not None:           # None: all modes
        count = whole_number('count', count, 1)
    angle = finite_number('angle', angle, 'rad')
    if model.gravity > 0.0:
        q0, mu = model.static_state(angle)
        J = (model.elastic_forces_dq(q0[None])
             + model.input_matrix_dq(q0[None], mu[None, model.nc:]))
    else:
        q0 = model.straight(angle)
        J = model.elastic_forces_dq(q0[None])
    K0 = -J[0]
    K0 = 0.5 * (K0 + K0.T)
    Z = scipy.linalg.null_space(held_constraint_jacobian(model, q0))
    Kr, Mr = Z.T @ K0 @ Z, Z.T @ model.M @ Z
    k = Kr.shape[0] if count is None else min(int(count), Kr.shape[0])
    w2, X = scipy.linalg.eigh(Kr, Mr, subset_by_index=[0, k - 1])
    freqs = np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi)
    phi = Z @ X
    return Modes(frequencies_hz=freqs, kinds=classify(model, phi, angle), shapes=phi)


def first_of_kind(modes: Modes, kind, index=0):
    """Frequency [Hz] of the ``index``-th mode labelled ``kind``."""
    if not isinstance(modes, Modes):
        raise ParameterError(f'modes must be the Modes of held_modes or free_modes, got {modes!r}')
    index = whole_number('index', index, 0)
    f = [fr for fr, kd in zip(modes.frequencies_hz, modes.kinds) if kd == kind]
    if len(f) <= index:
        raise ParameterError(f'fewer than {index + 1} {kind} modes computed (ask for more '
                             'modes with count)')
    return float(f[index])
