"""Initial guesses for Newton (README "Initial guess").

'rigid' carries the rest shape along z_d; 'quasi-static' adds the deflection that the
rigid motion's inertia loads hold at each instant (the default start below
COARSE_FIRST_MIN elements); 'coarse' solves the problem on a coarse ANCF mesh and
interpolates it (the default start from COARSE_FIRST_MIN elements on); 'paper'
simulates the stiff arm under the rigid input.
The order 'auto' tries them in lives in ``solve._strategies``.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ConvergenceError, ParameterError, StableInvError
from .collocation import SimpsonGrid
from .inverse_model import InverseModel
from .problem import Problem
from .spline import knot_derivatives, resample

GUESSES = ('auto', 'rigid', 'quasi-static', 'paper', 'coarse')
#: mesh continuation: the coarse mesh of the 'coarse' guess. Two elements already carry
#: the rotation of the deformed arm: from them N = 10 and 20 take one factorisation
#: (from the rigid motion three), from one element two and three (README "Initial guess")
COARSE_ELEMENTS = 2
#: from this many elements on, 'auto' starts with the 'coarse' guess (measured: N = 8
#: 0.98-1.06 -> 0.85-0.95 s, N = 10 1.55-1.77 -> 0.93-1.17 s, N = 20 5.9-6.0 ->
#: 2.9-3.4 s; at N = 4 and 6 the rigid motion is as fast or faster)
COARSE_FIRST_MIN = 8
#: the coarse guess is solved at twice the step, up to this step [s] (at h = 0.01 s: N = 4
#: coarse solve 0.145 -> 0.075 s, the fine Newton still one factorisation; at 0.03 s
#: N = 10 needed two)
COARSE_STEP_MAX = 0.02


#: 'quasi-static': sweeps of the point equations from the rigid motion (one sweep: N = 6
#: failed twice in a sweep of 8 motions, spurious and not converging; two: none)
QUASI_STATIC_SWEEPS = 2
#: ... and the largest static deflection (after the first sweep) it may add as it is, as
#: a fraction of the arm's length: beyond it the linearised deflection overshoots (0 ->
#: 30 deg in 0.3 s: 0.44 m, and Newton diverges from that guess) and is scaled down to
#: this. At 10 % some requests took more factorisations (0 -> 60 deg in 1 s, 0.080 m: 5
#: instead of 3); below 5 % none on N = 4 and 6 in the sweeps of README "Initial guess".
QUASI_STATIC_MAX_DEFLECTION = 0.05
#: ... a larger first-sweep deflection, up to this fraction of the length, is scaled down
#: to QUASI_STATIC_MAX_DEFLECTION (the rigid motion plus that much of the deflection, no
#: second sweep) instead of dropping the guess; beyond it the guess is not used (a
#: hopeless 0 -> 30 deg in 0.05 s deflects it by 16 m: its one attempt is the rigid one)
QUASI_STATIC_SCALE_LIMIT = 0.5
#: ... solved at every QUASI_STATIC_STRIDE-th grid point, the correction splined between
#: them. 2 = the nodes. Solved at a midpoint too, the point equations impose the servo
#: row there, which the discretisation imposes at the nodes only (``collocation``): q
#: then zig-zags between nodes and midpoints (N = 4: 3.7e-3 against 2.3e-3 m off the
#: solution) and the spline's v = q' carries that over 1/h (0.84 against 0.38 m/s off).
#: From the nodes, Newton takes fewer steps (README "Initial guess")
QUASI_STATIC_STRIDE = 2
#: 'coarse': one quasi-static sweep corrects the interpolated coarse solution on the
#: fine mesh, at every COARSE_SWEEP_STRIDE-th grid point (the correction is
#: interpolated between them)
COARSE_SWEEP_STRIDE = 4


class GuessNotUsed(ConvergenceError):
    """The guess does not apply to this request (it was not tried): the next one is."""


def quasi_static(inv: InverseModel, t: np.ndarray, X: np.ndarray,
                 sweeps: int = QUASI_STATIC_SWEEPS, stride: int = 1) -> np.ndarray:
    """X (K, nx) with q and mu corrected by ``sweeps`` Newton steps on the point
    equations (eq. 6 and the position-level constraint and servo rows, eqs. 7-8) at
    every point at once, v and w held; after each sweep v, w = q', q'' by the
    not-a-knot spline along t (``spline.knot_derivatives``). From the rigid motion the
    first sweep adds the deflection under its inertia loads with the reactions and
    the holding effort that keep the output on z_d. With ``stride`` > 1 the point
    equations are solved at every stride-th point (and the last) and the correction
    is interpolated between them by ``spline.resample``. Raises ConvergenceError
    where a point system is singular or the result is not finite.
    """
    n, p = inv.n, inv.p
    X = np.array(X, dtype=float)
    at = np.unique(np.r_[np.arange(0, t.size, stride), t.size - 1]) if stride > 1 else None
    ts = t if at is None else t[at]
    ref = inv.servo_reference(ts)
    for _ in range(sweeps):
        Xs = X if at is None else X[at]
        pj = inv.jacobian(ts, Xs)
        A = np.zeros((ts.size, n + p, n + p))
        A[:, :n, :n] = pj.dyn_q
        A[:, :n, n:] = pj.dyn_mu
        A[:, n:, :n] = pj.alg_q
        rhs = np.concatenate([inv.dynamics(ts, Xs), inv.algebraic(ts, Xs, ref)], axis=1)
        try:
            d = np.linalg.solve(A, -rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise ConvergenceError('quasi-static guess: singular point equations') from None
        if at is not None:
            d = resample(ts, d, t)
        X[:, :n] += d[:, :n]
        X[:, 3 * n:] += d[:, n:]
        X[:, n:2 * n], X[:, 2 * n:3 * n] = knot_derivatives(t, X[:, :n])
    if not np.all(np.isfinite(X)):
        raise ConvergenceError('quasi-static guess: not finite')
    return X


def quasi_static_first(problem: Problem) -> bool:
    """True where guess='auto' starts from the quasi-static guess: models that offer it,
    below COARSE_FIRST_MIN elements, at the position level (both kinds of boundary
    conditions: the eigenspace rows come from the grid's modes there, and from this
    guess N = 4 needs one factorisation)."""
    model = problem.model
    return ('quasi-static' in getattr(model, 'initial_guesses', ())
            and not coarse_first(model) and problem.servo_level() == 'position')


def coarse_first(model) -> bool:
    """True where guess='auto' starts from the coarse-mesh solution."""
    return 'coarse' in getattr(model, 'initial_guesses', ()) \
        and getattr(model, 'N', 0) >= COARSE_FIRST_MIN


def initial_guess(problem: Problem, inv: InverseModel, grid: SimpsonGrid, info: dict):
    """Starting point X0 (flat) for Newton and a note for meta (README "Initial guess").

    'rigid': the rest shape carried along z_d (the rigid motion; no simulation).
    'quasi-static': the rigid motion with ``quasi_static`` sweeps (deflection, reactions
             and effort under its inertia loads); a first-sweep deflection beyond
             QUASI_STATIC_MAX_DEFLECTION of the arm's length is scaled down to it (one
             sweep); GuessNotUsed beyond QUASI_STATIC_SCALE_LIMIT of it.
    'paper': the paper's guess -- u_rigid = z_d' applied to the arm with E = 1.2e9 Pa
             in a forward simulation, its states sampled on the grid.
    'coarse': mesh continuation for ANCF meshes finer than COARSE_ELEMENTS: solve on
             the coarse mesh (guess 'auto', at twice the step up to COARSE_STEP_MAX),
             interpolate the solution with the element shape functions in space and
             ``spline.resample`` in time, then one ``quasi_static`` sweep on the fine
             mesh at every COARSE_SWEEP_STRIDE-th point (position-level servo rows).
    'auto': 'coarse' from COARSE_FIRST_MIN elements on, else 'rigid' (``solve`` itself
            tries 'quasi-static' first below COARSE_FIRST_MIN, ``quasi_static_first``,
            and falls back along ``solve._strategies``).
    """
    kind = problem.guess
    if kind not in GUESSES:
        raise ParameterError(f"guess must be one of {', '.join(GUESSES)}, got {kind!r}")
    model = problem.model
    if kind == 'auto':   # solve() tries the others in turn on failure
        kind = 'coarse' if coarse_first(model) else 'rigid'
    if kind not in getattr(model, 'initial_guesses', ('rigid',)):
        raise ParameterError(f"guess '{kind}' is not defined for the {model.name} model "
                             f"(it has {', '.join(getattr(model, 'initial_guesses', ('rigid',)))})")
    if kind == 'rigid':
        return inv.rigid_guess(grid.t).ravel(), {'guess': 'rigid'}
    if kind == 'quasi-static':
        if inv.level != 'position':
            raise ParameterError("guess 'quasi-static' needs the position-level servo rows")
        X0 = inv.rigid_guess(grid.t)
        X = quasi_static(inv, grid.t, X0, sweeps=1,      # the static deflection
                         stride=QUASI_STATIC_STRIDE)
        deflection = float(np.abs(X[:, :inv.n] - X0[:, :inv.n]).max())
        limit = QUASI_STATIC_MAX_DEFLECTION * model.length
        if deflection > QUASI_STATIC_SCALE_LIMIT * model.length:
            # decided before the second sweep: a skip costs less
            raise GuessNotUsed(f'quasi-static guess not used: it deflects the arm by '
                               f'{deflection:.3g} m, more than '
                               f'{QUASI_STATIC_SCALE_LIMIT * model.length:.3g} m '
                               f'({QUASI_STATIC_SCALE_LIMIT:g} of its length)')
        if deflection > limit:
            # the linearised deflection overshoots: the rigid motion plus the part of it
            # within the limit (README "Initial guess": fewer factorisations than from
            # the rigid motion; a second sweep from there made it worse)
            scale = limit / deflection
            X = X0 + scale * (X - X0)
            return X.ravel(), {'guess': 'quasi-static', 'sweeps': 1,
                               'deflection_m': deflection, 'scaled': scale}
        X = quasi_static(inv, grid.t, X, sweeps=QUASI_STATIC_SWEEPS - 1,
                         stride=QUASI_STATIC_STRIDE)
        return X.ravel(), {'guess': 'quasi-static', 'sweeps': QUASI_STATIC_SWEEPS,
                           'deflection_m': deflection}
    if kind == 'coarse':
        from ..models.ancf.mesh import transfer_matrix
        from .solve import solve     # a sub-problem on the coarse mesh

        if model.N <= COARSE_ELEMENTS:
            return inv.rigid_guess(grid.t).ravel(), {'guess': 'rigid'}
        coarse_model = model.replace(elements=COARSE_ELEMENTS)
        # twice the step, up to COARSE_STEP_MAX, and a horizon that covers the fine one
        hc = max(grid.h, min(2.0 * grid.h, COARSE_STEP_MAX))
        pre, post = (np.ceil(info[k] / hc - 1e-9) * hc for k in ('pre', 'post'))
        try:
            # no actuator limit here: it holds for the fine u_ffw, not for the guess
            # guess 'auto': the 2-element arm starts from its quasi-static guess (one
            # factorisation where the rigid motion took two)
            coarse = solve(replace(problem, model=coarse_model, step=hc, pre=pre, post=post,
                                   guess='auto', progress=None, estimate_condition=False,
                                   initial_guess=None, u_max=0.0))
        except StableInvError as exc:   # a failed guess, not a verdict on the request
            raise ConvergenceError(f'the {COARSE_ELEMENTS}-element problem of the coarse '
                                   f'guess failed: {exc}') from exc
        T = transfer_matrix(coarse_model, model)
        X = np.concatenate([coarse.q @ T.T, coarse.v @ T.T, coarse.extras['w'] @ T.T,
                            coarse.extras['lam'], coarse.extras['effort']], axis=1)
        if coarse.t.size != grid.t.size or not np.allclose(coarse.t, grid.t, rtol=0,
                                                            atol=1e-9):
            X = resample(coarse.t, X, grid.t)
        if inv.level == 'position':
            # the fine mesh's deflection under the coarse motion's loads: the chord
            # steps then contract ~0.02 a step instead of 0.1-0.3 (N = 10: 7 -> 4)
            X = quasi_static(inv, grid.t, X, sweeps=1, stride=COARSE_SWEEP_STRIDE)
        return X.ravel(), {'guess': 'coarse', 'coarse_elements': COARSE_ELEMENTS,
                           'coarse_step': float(coarse.meta['step']),
                           'coarse_newton': coarse.meta['newton'],
                           'coarse_time_s': coarse.meta['solve_time_s']}
    # 'paper': forward simulation of the stiff arm under u_rigid
    from ..models.rigid_beam import RigidBeamInverse
    from ..simulation import simulate

    stiff = model.replace(E=1.2e9)
    t_u, u = RigidBeamInverse(problem.z_d).samples(grid.T0, grid.Tf, step=grid.h / 2)
    sim = simulate(stiff, t_u, u, grid.Tf, interpolation='simpson', step=grid.h / 2,
                   q0=model.equilibrium(problem.z_d(np.array([grid.T0]))[0]))
    cols = lambda a: np.stack([np.interp(grid.t, sim.t, a[:, i]) for i in range(a.shape[1])], 1)
    q, v = cols(sim.q), cols(sim.v)
    w = np.gradient(v, grid.t, axis=0)
    tau = cols(np.atleast_2d(sim.extras['tau']).reshape(sim.t.size, -1)) \
        if 'tau' in sim.extras else np.zeros((grid.npts, inv.m))
    X = np.concatenate([q, v, w, np.zeros((grid.npts, inv.nc)), tau], axis=1)
    return X.ravel(), {'guess': 'paper', 'stiff_E': 1.2e9}
