"""Boundary conditions of the stable-inversion BVP.

Every part is a set of rows acting on the unknowns x = [q, v, w, mu] (nx,) of the
first (T0) or last (Tf) grid point, with ``residual(x) -> (k,)`` and
``jacobian(x) -> (k, nx)``. A ``BoundaryConditions`` object stacks the parts of
both ends. Three kinds exist:

* consistency rows: the position/velocity levels of the geometric and servo
  constraints that the chosen discretisation does not impose itself;
* the *approximated* conditions (paper eqs. 25-26): selected states pinned to the
  equilibrium x_eq, L0 x(T0) = L0 x_eq, Lf x(Tf) = Lf x_eq;
* the *original* conditions (paper eqs. 21-22): x(T0) - x_eq has no component on
  the stable eigenspace, x(Tf) - x_eq none on the unstable one (``LinearRows`` of
  ``zero_dynamics.ZeroDynamics.annihilator``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError, SingularInverseError
from .inverse_model import InverseModel
from .zero_dynamics import ZeroDynamics


class ServoConsistency:
    """c(q) = 0 and h(q) = z_d(T) (level 'position') or C v = 0, H v = z_d'(T) ('velocity')."""

    def __init__(self, inv: InverseModel, t_end: float, level: str, include_geometric=True):
        self.inv, self.t, self.level = inv, float(t_end), level
        self.include_geometric = include_geometric
        self.k = (inv.nc if include_geometric else 0) + inv.m
        self._ref = inv.z_d(np.array([self.t]), 0 if level == 'position' else 1)[0]

    def _qv(self, x):
        n = self.inv.n
        return x[None, :n], x[None, n:2 * n]

    def residual(self, x):
        model = self.inv.model
        q, v = self._qv(x)
        if self.level == 'position':
            c, s = model.constraints(q)[0], model.output(q)[0] - self._ref
        else:
            # C(q) v and H(q) v: the acceleration terms at v -> 0, w -> v, without their
            # Jacobians (a residual is asked for at every Newton trial)
            s = model.output_jacobian(q)[0] @ v[0] - self._ref
            if not self.include_geometric:
                return s
            c = model.constraint_jacobian(q)[0] @ v[0]
        return np.concatenate([c, s]) if self.include_geometric else s

    def jacobian(self, x):
        model, inv = self.inv.model, self.inv
        n = inv.n
        q, v = self._qv(x)
        J = np.zeros((inv.nc + inv.m, inv.nx))
        if self.level == 'position':
            J[:inv.nc, :n] = model.constraint_jacobian(q)[0]
            J[inv.nc:, :n] = model.output_jacobian(q)[0]
        else:
            zero = np.zeros_like(v)
            # d(C(q) v)/dq and d(H(q) v)/dq are the q-Jacobians of the acceleration
            # terms evaluated with v -> 0 and w -> v.
            _, cq, _, cw = model.constraint_acceleration(q, zero, v)
            _, hq, _, hw = model.output_acceleration(q, zero, v)
            J[:inv.nc, :n], J[:inv.nc, n:2 * n] = cq[0], cw[0]
            J[inv.nc:, :n], J[inv.nc:, n:2 * n] = hq[0], hw[0]
        return J if self.include_geometric else J[inv.nc:]


class LinearRows:
    """R (x - x_ref) = 0 with constant rows R (k, nx): selections and eigenspace rows."""

    def __init__(self, R: np.ndarray, x_ref: np.ndarray, names=None):
        self.R = np.atleast_2d(np.asarray(R, dtype=float))
        self.x_ref = np.asarray(x_ref, dtype=float)
        self.k = self.R.shape[0]
        self.names = names or [f'row{i}' for i in range(self.k)]

    def residual(self, x):
        return self.R @ (x - self.x_ref)

    def jacobian(self, x):
        return self.R


def selection(indices, nx: int, x_ref: np.ndarray, names=None) -> LinearRows:
    """Binary selection L (paper eqs. 25-26): x[indices] = x_ref[indices]."""
    indices = np.atleast_1d(np.asarray(indices, dtype=int))
    R = np.zeros((indices.size, nx))
    R[np.arange(indices.size), indices] = 1.0
    return LinearRows(R, x_ref, names)


def default_selection(inv: InverseModel, q_eq: np.ndarray) -> np.ndarray:
    """Default approximated selection: every position the algebraic constraints leave free.

    The p = nc + m coordinates that the geometric and servo constraints determine
    are found by column-pivoted QR of G = [C; H] at rest (never pin a coordinate
    a constraint fixes); all other positions are pinned. Two-link arm: pins beta
    (paper eq. 27). ANCF arm: all nodal coordinates except the joint position
    (e1, e2) and the tip's r2.
    """
    import scipy.linalg as sla

    q = q_eq[None, :]
    G = np.vstack([inv.model.constraint_jacobian(q)[0], inv.model.output_jacobian(q)[0]])
    _, _, piv = sla.qr(G, pivoting=True, mode='economic')
    determined = set(piv[:G.shape[0]].tolist())
    return np.array([i for i in range(inv.n) if i not in determined])


@dataclass
class BoundaryConditions:
    """Rows at T0 (``start``) and at Tf (``end``); ``kind`` is 'approx' or 'original'."""

    start: list = field(default_factory=list)
    end: list = field(default_factory=list)
    kind: str = 'approx'
    description: dict = field(default_factory=dict)

    @property
    def k0(self) -> int:
        return sum(p.k for p in self.start)

    @property
    def kf(self) -> int:
        return sum(p.k for p in self.end)

    def residual(self, x0, xf) -> np.ndarray:
        parts = [p.residual(x0) for p in self.start] + [p.residual(xf) for p in self.end]
        return np.concatenate(parts) if parts else np.zeros(0)

    def jacobian(self, x0, xf):
        """(J0 (k0 + kf, nx), Jf (k0 + kf, nx)): derivatives w.r.t. x(T0) and x(Tf)."""
        nx = x0.shape[0]
        k0, kf = self.k0, self.kf
        J0 = np.zeros((k0 + kf, nx))
        Jf = np.zeros((k0 + kf, nx))
        r = 0
        for p in self.start:
            J0[r:r + p.k] = p.jacobian(x0)
            r += p.k
        for p in self.end:
            Jf[r:r + p.k] = p.jacobian(xf)
            r += p.k
        return J0, Jf


def _selection_indices(inv: InverseModel, indices, name: str) -> list:
    """The approximated selection as a list of distinct integers in [0, 2n), else
    ParameterError naming ``name`` and the range."""
    raw = list(np.atleast_1d(np.asarray(indices, dtype=object)).ravel())
    integral = all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in raw)
    ints = [int(i) for i in raw] if integral else []
    if not integral or any(not 0 <= i < 2 * inv.n for i in ints) or len(set(ints)) != len(ints):
        raise ParameterError(f'{name} must be distinct integer indices into [q, v], each >= 0 '
                             f'and < {2 * inv.n} for the {inv.model.name} model, got '
                             f'{indices!r}')
    return ints


def _pinned_rows(inv: InverseModel, indices, x_eq, where):
    indices = _selection_indices(inv, indices, 'select_start' if where == 'T0' else 'select_end')
    names = []
    coord = inv.model.coordinate_names()
    for i in indices:
        names.append((coord[i] if i < inv.n else coord[i - inv.n] + '_dot') + f'({where})')
    return selection(indices, inv.nx, x_eq, names)


def build_boundary_conditions(inv: InverseModel, zd: ZeroDynamics, kind: str, T0, Tf,
                              select_start=None, select_end=None,
                              zd_end: ZeroDynamics | None = None,
                              step: float | None = None) -> BoundaryConditions:
    """Boundary rows for the formulation of ``inv`` (see README "Boundary conditions").

    ``zd`` are the zero dynamics at the rest at z_d(T0), ``zd_end`` those at the rest
    at z_d(Tf) (default: the same; they differ where the rest shape depends on the
    output, e.g. under gravity): the original BCs take the eigenspaces of each at
    its own end, the approximated ones pin to each end's equilibrium.

    Acceleration level (index 1): position and velocity levels of all algebraic
    constraints at T0 (consistency), plus 2f - r dynamic rows.
    Position level at the nodes: approximated, the velocity level of all algebraic
    constraints at both ends (the Simpson scheme imposes it only on interval averages)
    plus the pinned states; original, the rows of the grid's own modes
    (``discrete_dichotomy``, which needs the ``step``; README "Boundary conditions on
    the grid"): its interval map has modes the continuous zero dynamics lack.
    """
    if kind not in ('approx', 'original'):
        raise ParameterError(f"bc must be 'approx' or 'original', got {kind!r}")
    z0, zf = inv.z_d(np.array([T0]))[0], inv.z_d(np.array([Tf]))[0]
    if kind == 'original' and inv.level == 'position':
        from .discrete_dichotomy import discrete_dichotomy   # it builds on this module
        if step is None:
            raise ValueError('the eigenspace conditions at the position level need the step')
        return _discrete_eigenspace_rows(discrete_dichotomy(inv, step, z0),
                                         discrete_dichotomy(inv, step, zf), zd)
    x0_eq, xf_eq = inv.equilibrium_point(z0), inv.equilibrium_point(zf)
    bc = BoundaryConditions(kind=kind)
    if inv.level == 'acceleration':
        bc.start += [ServoConsistency(inv, T0, 'position'), ServoConsistency(inv, T0, 'velocity')]
    else:
        bc.start.append(ServoConsistency(inv, T0, 'velocity'))
        bc.end.append(ServoConsistency(inv, Tf, 'velocity'))
    if kind == 'approx':
        d0, df = default_selection(inv, x0_eq[:inv.n]), default_selection(inv, xf_eq[:inv.n])
        given = [(name, sel) for name, sel in (('select_start', select_start),
                                                ('select_end', select_end)) if sel is not None]
        select_start = d0 if select_start is None else select_start
        select_end = df if select_end is None else select_end
        counts = [len(_selection_indices(inv, select_start, 'select_start')),
                  len(_selection_indices(inv, select_end, 'select_end'))]
        if given and sum(counts) != d0.size + df.size:
            # the discrete BVP is square only with this many pinned states in all
            raise ParameterError(
                f'with {" and ".join(n for n, _ in given)}, {counts[0]} states are pinned at '
                f'T0 and {counts[1]} at Tf; the approximated conditions of the {inv.model.name} '
                f'model need {d0.size + df.size} in all ({d0.size} at T0 and {df.size} at Tf '
                'by default: the positions the constraints and the servo constraint leave '
                'free)')
        bc.start.append(_pinned_rows(inv, select_start, x0_eq, 'T0'))
        bc.end.append(_pinned_rows(inv, select_end, xf_eq, 'Tf'))
        bc.description = {'pinned_T0': bc.start[-1].names, 'pinned_Tf': bc.end[-1].names}
        return bc
    # original, acceleration level: the continuous eigenspaces (two-link arm)
    zf_dyn = zd if zd_end is None else zd_end
    if zd.relative_degree > 2:
        raise SingularInverseError(
            f'relative degree {zd.relative_degree}: the acceleration-level formulation '
            "covers relative degree 2 only; use level='position'")
    if int(zf_dyn.unstable.sum()) != int(zd.unstable.sum()):
        raise SingularInverseError(
            'the zero dynamics at the start and end rest states have different numbers '
            f'of unstable eigenvalues ({int(zd.unstable.sum())} and '
            f'{int(zf_dyn.unstable.sum())}): the eigenspace boundary conditions do not '
            "fit; use bc='approx'")
    # Start on the unstable eigenspace: no stable (or centre) component at T0 (eq. 21);
    # end on the stable eigenspace: no unstable component at Tf (eq. 22).
    R0 = np.zeros((int((zd.stable | zd.centre).sum()), inv.nx))
    R0[:, :2 * inv.n] = zd.annihilator('unstable')
    bc.start.append(LinearRows(R0, x0_eq))
    Rf = np.zeros((int(zf_dyn.unstable.sum()), inv.nx))
    Rf[:, :2 * inv.n] = zf_dyn.annihilator('stable+centre')
    bc.end.append(LinearRows(Rf, xf_eq))
    bc.description = {'stable_rows_T0': int(zd.stable.sum()),
                      'centre_rows_T0': int(zd.centre.sum()),
                      'unstable_rows_Tf': int(zd.unstable.sum())}
    return bc


def _discrete_eigenspace_rows(start, end, zd: ZeroDynamics) -> BoundaryConditions:
    """Paper eqs. 21-22 on the grid: at T0 no component on the interval map's
    non-growing modes, at Tf none on its growing ones (``discrete_dichotomy``)."""
    if start.growing != end.growing:
        raise SingularInverseError(
            'the discretised inverse model has different numbers of growing modes at the '
            f'start and end rest states ({start.growing} and {end.growing}): the eigenspace '
            "boundary conditions do not fit; use bc='approx'")
    k0 = start.rows_start.shape[0]
    bc = BoundaryConditions(kind='original')
    bc.start.append(LinearRows(start.rows_start, start.x_eq,
                               [f'non-growing{i}(T0)' for i in range(k0)]))
    bc.end.append(LinearRows(end.rows_end, end.x_eq,
                             [f'growing{i}(Tf)' for i in range(end.growing)]))
    bc.description = {'rows_T0': k0, 'growing_rows_Tf': end.growing,
                      'unstable_zero_dynamics': int(zd.unstable.sum())}
    return bc
