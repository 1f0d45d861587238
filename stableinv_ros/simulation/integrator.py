"""Generalized-alpha integrator for index-3 constrained mechanical systems.

The scheme of Chung & Hulbert (1993) in the form of Arnold & Bruls (2007) for

    M(q) v' = f(q, v, t) + G(q)^T lam (+ B(q) u for a torque input),  g(q, t) = 0,

with g = c(q) (joint constraints, paper eq. 3) and, for a velocity-controlled
actuator (paper eq. 37), the position-level drive Gamma(q) - Gamma_ref(t) = 0,
Gamma_ref(t) = Gamma(T0) + int u dt (an ideal velocity source). Its reaction is the
actuator effort tau (B = dGamma/dq^T). Per step h, with the acceleration-like
variable a,

    q_{n+1} = q_n + h v_n + h^2 (1/2 - beta) a_n + h^2 beta a_{n+1}
    v_{n+1} = v_n + h (1 - gamma) a_n + h gamma a_{n+1}
    (1 - alpha_m) a_{n+1} + alpha_m a_n = (1 - alpha_f) v'_{n+1} + alpha_f v'_n

and the equations of motion and g(q_{n+1}, t_{n+1}) = 0 imposed at t_{n+1}.
Parameters from the spectral radius at infinity rho_inf in [0, 1]:

    alpha_m = (2 rho_inf - 1)/(rho_inf + 1),  alpha_f = rho_inf/(rho_inf + 1),
    gamma = 1/2 + alpha_f - alpha_m,          beta = (gamma + 1/2)^2 / 4.

Second order in q, v (Arnold & Bruls 2007, Thm. 1) for any rho_inf; the
multipliers are second order too with a consistent start. rho_inf = 1 is the
trapezoidal rule (no numerical dissipation; energy-conserving for linear systems:
use it for energy-drift checks); rho_inf < 1 damps modes with omega h >> 1 to a
per-step amplification rho_inf while low modes lose only O((omega h)^4) per step
(``spectral_radius`` evaluates it). Default rho_inf = 0.9: the ANCF shear and
thickness modes (omega h >> 1) lose 10 % per step, the modes that matter almost
nothing: at h = 2.5 ms, 1 - |lambda| = 3.4e-11 per step for the first bending mode
(1.66 Hz) and 2.9e-6 for the 28.7 Hz axial mode; spectral radius 0.9838 at
omega h = 10, 0.928 at omega h = 100.

Newton: the unknowns are Delta q and the scaled multipliers Delta mu, lam = beta' mu,
with beta' = (1 - alpha_m)/(h^2 beta (1 - alpha_f)), gamma' = gamma/(h beta):

    [ beta' M + d(M v')/dq - gamma' f_v - f_q - R_q    -beta' G^T ] [dq ]   [ -r      ]
    [ beta' G                                           0         ] [dmu] = [ -beta' g]

(the scaling of Arnold & Bruls keeps it well conditioned as h -> 0). Modified
Newton: the factorised iteration matrix (dense LAPACK LU up to 400 unknowns, SuperLU
above) is reused across steps while the increments contract with a rate <= 0.25,
and refreshed at the current iterate otherwise; iterations stop by the
Hairer-Wanner estimate theta/(1 - theta) |dq| <= tol (1 + |q|_inf); steps are halved
(6 levels) if even a fresh matrix does not converge. For models whose coordinates
are planar vectors (they expose ``frame_angle(q)``, as the ANCF arm does), the
stored matrix is co-rotated by the change of frame angle, A(R q) = T A(q) T^T, so
a large rigid rotation alone never forces a refresh. Bending is not a rigid
rotation: in a stiff beam that vibrates, the axial stiffness turns with each
element, and a matrix one step old can contract at a rate near 1. So after a stale
matrix failed (contraction rate >= STALE_LIMIT), the next steps start with a fresh
one (a run of 1, 2, 4, ... MAX_FRESH_RUN steps while stale tries keep failing,
halved when one works): ANCF N = 10 under the rigid input at 20 ms, 3.4 -> 2.85
iterations per step; steps of 1-5 ms are left as they were.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.sparse
import scipy.sparse.linalg

from ..errors import ParameterError, SimulationError
from ..params import finite_number, real_array, whole_number
from ..models.base import MultibodyModel
from ..results import output_error

#: largest Newton tolerance of a step (relative to 1 + max |q|)
MAX_TOL = 1e-4
#: systems up to this size use dense LU, larger ones sparse LU (SuperLU, COLAMD)
DENSE_MAX = 400
_getrf = scipy.linalg.lapack.dgetrf
_getrs = scipy.linalg.lapack.dgetrs


def _rho_inf(rho_inf) -> float:
    r = finite_number('rho_inf', rho_inf)
    if not 0.0 <= r <= 1.0:
        raise ParameterError(f'rho_inf must be in [0, 1], got {rho_inf!r}')
    return r


def alpha_parameters(rho_inf):
    """(alpha_m, alpha_f, gamma, beta) of generalized-alpha for rho_inf in [0, 1]."""
    r = _rho_inf(rho_inf)
    am = (2.0 * r - 1.0) / (r + 1.0)
    af = r / (r + 1.0)
    gam = 0.5 + af - am
    return am, af, gam, 0.25 * (gam + 0.5) ** 2


def spectral_radius(rho_inf, omega_h):
    """Spectral radius of one step on x'' + omega^2 x = 0 at omega h (scalar or (J,)).

    Builds the amplification matrix of (x, v, v', a) column by column.
    """
    am, af, gam, beta = alpha_parameters(rho_inf)
    wh_all = np.atleast_1d(real_array('omega_h', omega_h))
    if not (np.all(np.isfinite(wh_all)) and np.all(wh_all >= 0.0)):
        raise ParameterError(f'omega_h must be finite and >= 0, got {omega_h!r}')
    out = []
    for wh in wh_all:
        h, w2 = 1.0, wh * wh
        A = np.zeros((4, 4))
        for k in range(4):
            x, v, vd, a = np.eye(4)[k]
            # solve for vd1: vd1 + w2 x1 = 0, x1 = x + h v + h^2 (1/2-beta) a + h^2 beta a1,
            # a1 = ((1-af) vd1 + af vd - am a)/(1-am)
            c0 = x + h * v + h * h * (0.5 - beta) * a + h * h * beta * (af * vd - am * a) / (1 - am)
            c1 = h * h * beta * (1 - af) / (1 - am)
            vd1 = -w2 * c0 / (1.0 + w2 * c1)
            a1 = ((1 - af) * vd1 + af * vd - am * a) / (1 - am)
            x1 = x + h * v + h * h * ((0.5 - beta) * a + beta * a1)
            v1 = v + h * ((1 - gam) * a + gam * a1)
            A[:, k] = [x1, v1, vd1, a1]
        out.append(np.max(np.abs(np.linalg.eigvals(A))))
    return np.array(out) if np.ndim(omega_h) else float(out[0])


#: longest run of one ``run``/``advance`` call, in steps (as ``simulate``'s limit)
MAX_STEPS = 1_000_000
#: smallest integrator step [s]
MIN_STEP = 1e-9


def _initial_vector(name: str, value, n: int, what: str = 'coordinates') -> np.ndarray:
    """``value`` as a finite float vector of the model's n coordinates (or inputs: ``what``),
    a copy; ParameterError naming ``name`` otherwise."""
    sym = 'm' if what == 'inputs' else 'n'
    try:
        x = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} must be {n} numbers (the model has {sym} = {n} '
                             f'{what}), got {value!r}') from None
    if x.size != n:
        raise ParameterError(f'{name} must have {n} entries (the model has {sym} = {n} '
                             f'{what}), got {x.size}')
    x = x.reshape(n)
    if not np.all(np.isfinite(x)):
        raise ParameterError(f'{name} must be finite')
    return x


class Simulator:
    """Stateful forward simulation of any MultibodyModel (the ROS plant node's core).

    ``Simulator(model, step=None, rho_inf=0.9, tol=1e-8, max_iter=8)``;
    ``step`` [s] is the largest internal step (default ``default_step(model)``).
    Use ``reset(q0, v0=None, t0=0.0)`` and then ``advance(t_next, u_hold)``, which
    holds the input constant over [t, t_next] like a velocity interface holding the
    last command (velocity input: Gamma_ref grows by u_hold (t - t_n); torque: B u).
    State: ``t``, ``q``, ``v``, ``z``, ``lam`` (joint reactions), ``tau`` (actuator
    effort), ``gamma_ref`` (velocity input), ``stats``.
    """

    #: longest run of steps that start with a fresh Newton matrix after a stale one
    #: failed (0: always try the stored matrix first)
    MAX_FRESH_RUN = 64
    #: a stale matrix that contracts at this rate or slower starts the fresh runs; a
    #: milder failure is only refreshed in its step (with 0.25, steps of 1-5 ms took
    #: 2x the matrices for no fewer iterations)
    STALE_LIMIT = 0.4

    def __init__(self, model: MultibodyModel, step=None, rho_inf=0.9, tol=1e-8, max_iter=8):
        if not isinstance(model, MultibodyModel):
            raise ParameterError(f'model must be a MultibodyModel, got {type(model).__name__}')
        self.model = model
        self.h = default_step(model) if step is None else finite_number('step', step, 's')
        if not MIN_STEP <= self.h <= 1.0:
            raise ParameterError(f'step must be a finite number >= {MIN_STEP:g} and <= 1 s, '
                                 f'got {step!r}')
        r = _rho_inf(rho_inf)
        self.rho_inf = r
        self.am, self.af, self.gam, self.beta = alpha_parameters(r)
        if not 0.0 < finite_number('tol', tol) <= MAX_TOL:
            # above it Newton "converges" on a wrong state or fails as if it diverged
            raise ParameterError(f'tol must be > 0 and <= {MAX_TOL:g}, got {tol!r}')
        self.tol, self.max_iter = float(tol), whole_number('max_iter', max_iter, 1, 100)
        #: largest accepted contraction rate of the (modified) Newton increments
        self.max_rate = 0.25
        self._fresh_left, self._fresh_run = 0, min(1, self.MAX_FRESH_RUN)
        self._stale_failed = False
        self.extrapolate = True
        self.velocity = model.input_kind == 'velocity'
        self.r = model.nc + (model.m if self.velocity else 0)
        self._M = model.mass_matrix(np.zeros((1, model.n)))[0] if model.constant_mass else None
        self._lu = None
        self._lu_h = None
        self._lu_solve = None           # set with _lu (the factor's solve)
        self._lu_angle = 0.0            # the frame angle _lu was made at (co-rotated reuse)
        self._theta = 0.5
        # co-rotated reuse of the Newton matrix for models whose coordinates and joint
        # constraints are planar vectors (they expose frame_angle(q), e.g. the ANCF arm)
        self._corot = callable(getattr(model, 'frame_angle', None))
        self._nvec = model.n + model.nc
        # df/dv enters the Newton matrix only where the model's pattern has entries
        self._velocity_forces = bool(np.any(model.sparsity().forces_v))
        # linear joint constraints: their rows of G, kept (the drive rows follow q)
        self._G_joint = None
        if model.linear_constraints:
            self._G_joint = np.zeros((self.r, model.n))
            self._G_joint[:model.nc] = model.constraint_jacobian(np.zeros((1, model.n)))[0]
        self.stats = {'steps': 0, 'newton_iterations': 0, 'jacobians': 0, 'step_halvings': 0}
        self._ready = False
        self._predictors = {}
        self._rhs = np.empty(model.n + self.r)          # the Newton right-hand side
        self._bpM, self._bpM_h = None, None
        # d(C^T lam + B tau)/dq enters the Newton matrix at its structural non-zeros only
        # (ANCF: the 2 x 2 Hessian of the drive angle, not a full n x n subtraction)
        pattern = model.sparsity().reaction_q
        self._reaction_entries = (np.nonzero(pattern) if pattern.sum() < pattern.size // 4
                                  else (slice(None), slice(None)))
        am, af = self.am, self.af
        self._a_of_vdot = (1 - af) / (1 - am)
        self._a_of_history = np.array([0.0, 0.0, af, -am, 0.0]) / (1 - am)

    # -- state ---------------------------------------------------------------------
    @property
    def t(self):
        return self._t

    @property
    def q(self):
        return self._H[0].copy()

    @property
    def v(self):
        return self._H[1].copy()

    @property
    def z(self):
        return self.model.output(self._H[0][None])[0]

    @property
    def lam(self):
        return self._lam[:self.model.nc].copy()

    @property
    def tau(self):
        """Actuator effort: the drive reaction (velocity input) or the last torque."""
        return self._lam[self.model.nc:].copy() if self.velocity else self._tau.copy()

    @property
    def gamma_ref(self):
        return self._gref.copy()

    def reset(self, q0, v0=None, t0=0.0, u0=None, du0=None):
        """Start at (q0, v0) at time t0 with consistent accelerations.

        ``u0``, ``du0``: input and its rate at t0 (default 0), for the initial
        acceleration level. Raises ParameterError for inconsistent q0 (|c| > 1e-8).
        Clears the stored Newton matrix and ``stats``. Returns self.
        """
        m = self.model
        q0 = _initial_vector('q0', q0, m.n)
        v0 = np.zeros(m.n) if v0 is None else _initial_vector('v0', v0, m.n)
        c = m.constraints(q0[None])[0]
        if c.size and np.max(np.abs(c)) > 1e-8:
            raise ParameterError(f'initial coordinates violate the joint constraints '
                                 f'(max |c| = {np.max(np.abs(c)):.3g})')
        self._t = finite_number('t0', t0, 's')
        self._lu, self._lu_h, self._theta = None, None, 0.5      # a new run: fresh matrix
        self._fresh_left, self._fresh_run = 0, min(1, self.MAX_FRESH_RUN)
        self.stats = dict.fromkeys(self.stats, 0)
        u0 = np.zeros(m.m) if u0 is None else _initial_vector('u0', u0, m.m, 'inputs')
        du0 = np.zeros(m.m) if du0 is None else _initial_vector('du0', du0, m.m, 'inputs')
        self._tau = np.zeros(m.m) if self.velocity else u0.copy()
        try:
            self._gref = (m.actuated_coordinate(q0[None])[0][0] if self.velocity
                          else np.zeros(0))
            vdot, self._lam = self._consistent_acceleration(q0, v0, self._t, u0, du0)
        except (ZeroDivisionError, np.linalg.LinAlgError, scipy.linalg.LinAlgError) as exc:
            # e.g. an ANCF q0 of zeros: no slope vector at the joint, no joint angle
            raise ParameterError(f'q0 is no configuration of the {m.name} model that it can '
                                 f'start from ({type(exc).__name__}: {exc})') from None
        # the history the predictor uses: q, v, v', a and the v' of the step before
        self._H = np.stack([q0, v0, vdot, vdot, vdot])
        self._h_prev = self.h
        self._ready = True
        return self

    def state(self) -> tuple:
        """The state for ``restore``: time, history, reactions, drive and the Newton
        matrix in use (a factor is never changed in place, so its reference is kept)."""
        if not self._ready:
            raise SimulationError('call reset(q0) before taking the state')
        matrix = (self._lu, self._lu_h, self._lu_solve, self._lu_angle, self._theta,
                  self._fresh_left, self._fresh_run)
        return (self._t, self._H.copy(), self._h_prev, self._lam.copy(), self._gref.copy(),
                self._tau.copy(), matrix)

    def restore(self, state: tuple) -> 'Simulator':
        """Go back to exactly a ``state()`` of this simulator, its Newton matrix included
        (e.g. to before a step that failed): the steps from there are the same steps.
        Returns self."""
        try:
            t, H, h_prev, lam, gref, tau, matrix = state
            ok = isinstance(H, np.ndarray) and H.shape == (5, self.model.n)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ParameterError('restore takes a state() of a simulator of the same model')
        self._t, self._H, self._h_prev = t, H.copy(), h_prev
        self._lam, self._gref, self._tau = lam.copy(), gref.copy(), tau.copy()
        (self._lu, self._lu_h, self._lu_solve, self._lu_angle, self._theta,
         self._fresh_left, self._fresh_run) = matrix
        self._ready = True
        return self

    def _consistent_acceleration(self, q, v, t, u, du):
        """Solve the index-1 system for v'(t0) and lam(t0) (paper eqs. 2-3 differentiated)."""
        m = self.model
        M = self._mass(q)
        f = m.forces(q[None], v[None], np.array([t]))[0]
        G = self._constraint_jacobian(q)
        rhs_g = -m.constraint_curvature(q[None], v[None])[0][0] if m.nc else np.zeros(0)
        if self.velocity:
            # Gamma'' = u' : dGamma v' + v.Hess(Gamma).v = u'
            hess = m.input_matrix_dq(q[None], np.ones(m.m))[0]
            rhs_g = np.concatenate([rhs_g, du - np.atleast_1d(v @ hess @ v)])
        else:
            f = f + m.input_matrix(q[None])[0] @ u
        n, r = m.n, self.r
        A = np.zeros((n + r, n + r))
        A[:n, :n], A[:n, n:], A[n:, :n] = M, -G.T, G
        try:
            x = np.linalg.solve(A, np.concatenate([f, rhs_g]))
        except np.linalg.LinAlgError:
            raise SimulationError('initial accelerations: singular constraint system') from None
        return x[:n], x[n:]

    # -- model pieces ------------------------------------------------------------------
    def _mass(self, q):
        return self._M if self._M is not None else self.model.mass_matrix(q[None])[0]

    def _scaled_mass(self, q, h, bp):
        """beta' M (n, n), kept for the last h where M is constant."""
        if self._M is None:
            return bp * self._mass(q)
        if self._bpM_h != h:
            self._bpM, self._bpM_h = bp * self._M, h
        return self._bpM

    def _constraint_jacobian(self, q):
        return self._constraint_parts(q, self._gref)[1]

    def _constraint_parts(self, q, gref):
        """g(q, t) (r,) and G = dg/dq (r, n): joint constraints, then the drive."""
        m = self.model
        nc, qk = m.nc, q[None]
        g = np.empty(self.r)
        g[:nc] = m.constraints(qk)[0]
        if self._G_joint is not None:          # linear constraints: C kept, drive rows
            G = self._G_joint                  # rewritten (callers use G at once)
        else:
            G = np.empty((self.r, m.n))
            G[:nc] = m.constraint_jacobian(qk)[0]
        if self.velocity:
            gam, dgam = m.actuated_coordinate(qk)
            # gamma(q) is an atan2 angle, gref the integrated input: their difference
            # wrapped, so that a joint turning through +-180 deg is no 2 pi jump
            g[nc:] = output_error(gam[0], gref)
            G[nc:] = dgam[0]
        return g, G

    def _newton_rhs(self, out, q, v, vdot, lam, t, tau, gref, bp):
        """The Newton right-hand side [r; beta' g] (module docstring) into ``out``
        (n + r,): r = M v' - f - G^T lam (- B tau for a torque input), g (r,) the
        constraints and the drive."""
        m = self.model
        n = m.n
        g, G = self._constraint_parts(q, gref)
        r = out[:n]
        np.matmul(self._mass(q), vdot, out=r)
        r -= m.forces(q[None], v[None], np.array([t]))[0]
        r -= lam @ G
        if not self.velocity:
            r -= m.input_matrix(q[None])[0] @ tau
        np.multiply(g, bp, out=out[n:])
        return out

    def _iteration_matrix(self, q, v, vdot, lam, t, tau, h):
        """Assemble and factorise the Newton matrix (module docstring) for step h."""
        m = self.model
        bp = (1 - self.am) / (h * h * self.beta * (1 - self.af))
        gp = self.gam / (h * self.beta)
        qk = q[None]
        fq, fv = m.forces_jacobian(qk, v[None], np.array([t]))
        n, r = m.n, self.r
        A = np.empty((n + r, n + r))
        S = A[:n, :n]                                   # written in place
        np.subtract(self._scaled_mass(q, h, bp), fq[0], out=S)
        if self._velocity_forces:
            S -= gp * fv[0]
        if not m.constant_mass:
            S += m.mass_matrix_dq(qk, vdot[None])[0]
        nc = m.nc
        R = self._reaction_entries                     # structural non-zeros (or all)
        if nc and self._G_joint is None:
            S[R] -= m.constraint_reaction_dq(qk, lam[None, :nc])[0][R]
        S[R] -= m.input_matrix_dq(qk, (lam[nc:] if self.velocity else tau)[None])[0][R]
        G = self._constraint_jacobian(q)
        np.multiply(G.T, -bp, out=A[:n, n:])
        np.multiply(bp, G, out=A[n:, :n])
        A[n:, n:] = 0.0
        self.stats['jacobians'] += 1
        # one sum instead of an elementwise test: NaN and +-inf make it non-finite
        if not math.isfinite(A.sum()):
            raise SimulationError(f'non-finite iteration matrix at t = {t:.6g} s')
        if n + r <= DENSE_MAX:
            # A^T is A's memory in Fortran order: LAPACK factors it in place, and
            # getrs solves with the transpose of that factor
            lu, piv, info = _getrf(A.T, overwrite_a=1)
            if info != 0:
                raise SimulationError(f'singular iteration matrix at t = {t:.6g} s')
            self._lu_solve = lambda b: _getrs(lu, piv, b, trans=1)[0]
        else:
            lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(A))
            self._lu_solve = lu.solve
        self._lu, self._lu_h = lu, h
        self._lu_angle = self._frame_angle(q) if self._corot else 0.0

    def _frame_angle(self, q):
        return float(self.model.frame_angle(q[None])[0])

    def _solve(self, b, q):
        """Solve with the stored factorisation, co-rotated to the frame of q if the model
        allows it (see ``frame_angle``): A(R q) = T A(q) T^T, so x = T A^-1 T^T b."""
        if not self._corot:
            return self._lu_solve(b)
        d = self._frame_angle(q) - self._lu_angle
        if abs(d) < 1e-12:
            return self._lu_solve(b)
        c, s = math.cos(d), math.sin(d)
        R = np.array([[c, -s], [s, c]])
        k = self._nvec
        y = b.copy()
        y[:k] = (b[:k].reshape(-1, 2) @ R).ravel()           # T^T b
        x = self._lu_solve(y)
        x[:k] = (x[:k].reshape(-1, 2) @ R.T).ravel()         # T x
        return x

    # -- one step --------------------------------------------------------------------------
    def _predictor_matrix(self, h, rho):
        """C (3, 5) with [q, v, v'] of the predictor = C @ [q, v, v', a, v'_prev] (the
        history ``_H``): v' extrapolated linearly, v'_1 = (1 + rho) v'_0 - rho v'_prev
        (rho = h / h_prev, 0 without extrapolation), and a, q, v by the
        generalized-alpha relations of the module docstring; and coef (3, 1) with
        d[q, v, v'] = coef dq in Newton. Cached per (h, rho)."""
        key = (h, rho)
        C = self._predictors.get(key)
        if C is None:
            am, af, gam, beta = self.am, self.af, self.gam, self.beta
            vd = np.array([0.0, 0.0, 1.0 + rho, 0.0, -rho])
            a = ((1 - af) * vd + af * np.array([0, 0, 1.0, 0, 0])
                 - am * np.array([0, 0, 0, 1.0, 0])) / (1 - am)
            q = np.array([1.0, h, 0.0, h * h * (0.5 - beta), 0.0]) + h * h * beta * a
            v = np.array([0.0, 1.0, 0.0, h * (1 - gam), 0.0]) + h * gam * a
            bp = (1 - am) / (h * h * beta * (1 - af))
            C = self._predictors[key] = (np.stack([q, v, vd]),
                                         np.array([[1.0], [gam / (h * beta)], [bp]]))
            if len(self._predictors) > 64:
                self._predictors.pop(next(iter(self._predictors)))
        return C

    def _try_step(self, h, t1, gref1, tau1, fresh):
        """Newton iterations for one step to t1; returns (X (3, n): q, v, v'; a; lam) of
        the new state, or None."""
        n = self.model.n
        bp = (1 - self.am) / (h * h * self.beta * (1 - self.af))
        C, coef = self._predictor_matrix(h, h / self._h_prev if self.extrapolate else 0.0)
        X = C @ self._H
        q, v, vdot = X                # views: the Newton updates of X reach them
        lam = self._lam.copy()
        # a stale matrix of a slightly different h only slows the contraction down
        if fresh or self._lu is None or abs(self._lu_h - h) > 1e-6 * h:
            self._iteration_matrix(q, v, vdot, lam, t1, tau1, h)
            self._theta, fresh = 0.5, True      # fresh: the matrix is of this step
        scale = self.tol * (1.0 + max(float(q.max()), -float(q.min())))
        prev = None
        rhs = self._rhs
        for _ in range(self.max_iter):
            self._newton_rhs(rhs, q, v, vdot, lam, t1, tau1, gref1, bp)
            # the solve is linear: the negated increment from the residual itself
            dx = self._solve(rhs, q)
            dq = dx[:n]
            X -= coef * dq
            lam -= bp * dx[n:]
            self.stats['newton_iterations'] += 1
            err = max(float(dq.max()), -float(dq.min()))
            if not math.isfinite(err):
                return None
            # Hairer-Wanner stopping: the remaining error of a contraction with rate
            # theta is about theta/(1 - theta) times the last increment; in the first
            # iteration theta is the rate seen in the previous step
            theta = err / prev if prev else self._theta
            if err <= 1e-3 * scale or (theta < 1.0 and theta / (1.0 - theta) * err <= scale):
                if prev:
                    self._theta = max(theta, 1e-3)
                # a of the new step: ((1 - af) v'_1 + af v'_0 - am a_0) / (1 - am)
                a = self._a_of_vdot * vdot
                a += self._a_of_history @ self._H
                return X, a, lam
            if prev and theta > self.max_rate:   # too slow for modified Newton
                self._stale_failed = self._stale_failed or (not fresh
                                                            and theta >= self.STALE_LIMIT)
                if fresh or theta >= 1.0:
                    return None                   # diverging: restart or halve the step
                # refresh the matrix at the current iterate and go on from there
                self._iteration_matrix(q, v, vdot, lam, t1, tau1, h)
                self._theta, fresh, err = 0.5, True, None
            prev = err
        return None

    def _step(self, h, t1, drive, depth=0):
        """One step of size h to t1 (recursively halved on failure, 6 levels)."""
        d = drive(t1)
        if not (isinstance(d, np.ndarray) and d.ndim == 1 and d.dtype == float
                and d.size == self.model.m):
            try:
                d = np.atleast_1d(np.asarray(d, dtype=float))
            except (TypeError, ValueError):
                d = None
            if d is None or d.shape != (self.model.m,) or not np.all(np.isfinite(d)):
                raise ParameterError(f'drive(t) must return {self.model.m} finite number(s) '
                                     f'(Gamma_ref [rad] or tau [N m]), got {drive(t1)!r} at '
                                     f't = {t1:g} s')
        gref1, tau1 = (d, self._tau) if self.velocity else (self._gref, d)
        # after a stale matrix failed, the next steps start with a fresh one (a run that
        # doubles while stale ones keep failing and halves when one works): a stiff
        # beam in vibration can outdate the matrix in every step, and each failed try
        # costs two iterations before the refresh
        started_fresh = self._fresh_left > 0
        self._fresh_left -= started_fresh
        self._stale_failed = False
        out = self._try_step(h, t1, gref1, tau1, fresh=started_fresh)
        if not started_fresh:
            if self._stale_failed:
                self._fresh_left = self._fresh_run
                self._fresh_run = min(2 * self._fresh_run, self.MAX_FRESH_RUN)
            else:
                self._fresh_run = max(min(1, self.MAX_FRESH_RUN), self._fresh_run // 2)
        if out is None:
            out = self._try_step(h, t1, gref1, tau1, fresh=True)
        if out is None:
            if depth >= 6:
                raise SimulationError(f'Newton did not converge at t = {t1:.6g} s even with '
                                      f'step {h:.3g} s; the state may have diverged')
            self.stats['step_halvings'] += 1
            self._step(0.5 * h, t1 - 0.5 * h, drive, depth + 1)
            self._step(0.5 * h, t1, drive, depth + 1)
            return
        X, a, lam = out
        if not math.isfinite(float(X[:2].sum())):
            raise SimulationError(f'non-finite state at t = {t1:.6g} s')
        H = np.empty_like(self._H)
        H[:3], H[3], H[4] = X, a, self._H[2]
        self._H, self._h_prev, self._lam = H, h, lam
        self._t, self._gref, self._tau = t1, gref1, tau1
        self.stats['steps'] += 1

    # -- public stepping -------------------------------------------------------------------
    def run(self, t_next, drive):
        """Integrate to t_next with ``drive(t)`` -> Gamma_ref(t) (velocity) or tau(t) (torque).

        Uses equal steps no larger than ``step``. Returns self.
        """
        if not self._ready:
            raise SimulationError('call reset(q0) before advancing the simulator')
        if not callable(drive):
            raise ParameterError(f'drive must be a callable drive(t) -> Gamma_ref or tau, '
                                 f'got {drive!r}')
        span = finite_number('t_next', t_next, 's') - self._t
        if span < -1e-12:
            raise ParameterError(f't_next must be >= the current time {self._t:.6g} s, '
                                 f'got {t_next!r}')
        if span <= 1e-12:
            return self
        k = max(1, math.ceil(span / self.h - 1e-9))
        if k > MAX_STEPS:       # hours of integration (advance(1e6, ...) hung)
            raise ParameterError(f't_next = {t_next!r} s is {k:.3g} steps of {self.h:.3g} s '
                                 f'away, more than {MAX_STEPS:.0e}: advance in shorter spans '
                                 'or give a larger step')
        h = span / k
        t0 = self._t
        # a diverging step ends in SimulationError (non-finite state, no convergence):
        # numpy's overflow warnings on the way only printed lines before that error
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            for i in range(1, k + 1):
                t1 = t0 + i * h if i < k else float(t_next)
                self._step(h, t1, drive)
        return self

    def at_rest(self, v_tol: float = 1e-8, a_tol: float = 1e-4) -> bool:
        """Velocities within ``v_tol`` and accelerations within ``a_tol`` (SI units).

        Under a zero input such a state stays where it is. ``a_tol``: the reference
        shape of the 10-element ANCF arm has accelerations of 1.5e-6-4e-6 m/s^2 from
        the round-off of its elastic forces; 1e-4 m/s^2 at the turning point of its
        first bending mode (omega^2 = 110 1/s^2) is an amplitude of 1e-6 m.
        """
        v_tol, a_tol = finite_number('v_tol', v_tol, 'm/s'), finite_number('a_tol', a_tol, 'm/s^2')
        return bool(np.abs(self._H[1]).max(initial=0.0) <= v_tol
                    and np.abs(self._H[2]).max(initial=0.0) <= a_tol)

    def hold(self, t_next):
        """Move time to ``t_next`` without integrating: for a state ``at_rest()`` under a
        zero input, where every step would give the same state again. Returns self."""
        if not self._ready:
            raise SimulationError('call reset(q0) before holding the simulator')
        t = finite_number('t_next', t_next, 's')
        if t < self._t:
            raise ParameterError(f'hold: t_next = {t_next!r} is before t = {self._t!r}')
        self._t = t
        return self

    def advance(self, t_next, u_hold):
        """Integrate to t_next holding the input u_hold (m,) constant. Returns self.

        A torque that changes here jumps at t (a zero-order hold): the stored v'(t) and
        the acceleration-like a(t) of the history move by the jump of the consistent
        acceleration (``_torque_jump``), so that the first step sees the new torque over
        its whole length. The history's v'(t) used to keep the old torque, and its
        weight alpha_f in the step (eq. of a, module docstring) delayed the input by
        alpha_f h: 0.47 ms for one 1 ms step per sample (two-link arm, 1 kHz midpoint
        samples: 0.033 deg from an exact ZOH solution, 4.5e-5 deg now).
        """
        if not self._ready:
            raise SimulationError('call reset(q0) before advancing the simulator')
        u = _initial_vector('u_hold', u_hold, self.model.m, 'inputs')
        if self.velocity:
            t0, g0 = self._t, self._gref.copy()
            return self.run(t_next, lambda t: g0 + u * (t - t0))
        if not np.array_equal(u, self._tau):
            span = finite_number('t_next', t_next, 's') - self._t
            if span < -1e-12:      # refused before the jump: a failed call changes nothing
                raise ParameterError(f't_next must be >= the current time {self._t:.6g} s, '
                                     f'got {t_next!r}')
            self._torque_jump(u)
        return self.run(t_next, lambda t: u)

    def _torque_jump(self, u):
        """The held torque becomes u at the current time: v' (right limit, consistent with
        u at the current q, v), and a and the v' of the step before (the predictor's)
        shift by the same jump; the reactions follow. (Without the predictor's shift the
        jump was extrapolated twice, and at the default Newton tolerance a zero-order
        hold converged to first order only: two-link, 4 steps a sample, 2.1e-5 -> 1.0e-6
        deg against an exact hold; a review.)"""
        H = self._H
        vdot, lam = self._consistent_acceleration(H[0], H[1], self._t, u, np.zeros_like(u))
        jump = vdot - H[2]
        H = H.copy()              # a state() taken before keeps its own history
        H[2] = vdot
        H[3] = H[3] + jump
        H[4] = H[4] + jump
        self._H, self._lam, self._tau = H, lam, u.copy()


def default_step(model: MultibodyModel):
    """Default internal step [s]: 5 ms for the ANCF arm, 1 ms otherwise.

    For the ANCF arm (N = 10) driven by a stable-inversion input, 5 ms keeps the tip
    angle within 3e-3 deg of a 0.25 ms reference; the large residual oscillation of
    the rigid-beam input (5.4 deg) needs 2.5 ms for 8e-3 deg (0.03 deg at 5 ms): the
    error is the O((omega h)^2) period error of the bending modes
    (benchmarks/simulate_ancf.py).
    """
    return getattr(model, 'default_sim_step', 1e-3)
