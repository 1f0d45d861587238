"""Initial guesses for Newton (README "Initial guess").

'rigid' carries the rest shape along z_d; 'coarse' solves the problem on a coarse
ANCF mesh and interpolates it (the default start from COARSE_FIRST_MIN elements on);
'paper' simulates the stiff arm under the rigid input.
The order 'auto' tries them in lives in ``solve._strategies``.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ConvergenceError, ParameterError, StableInvError
from .collocation import SimpsonGrid
from .inverse_model import InverseModel
from .problem import Problem
from .spline import resample

GUESSES = ('auto', 'rigid', 'paper', 'coarse')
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


def coarse_first(model) -> bool:
    """True where guess='auto' starts from the coarse-mesh solution."""
    return 'coarse' in getattr(model, 'initial_guesses', ()) \
        and getattr(model, 'N', 0) >= COARSE_FIRST_MIN


def initial_guess(problem: Problem, inv: InverseModel, grid: SimpsonGrid, info: dict):
    """Starting point X0 (flat) for Newton and a note for meta (README "Initial guess").

    'rigid': the rest shape carried along z_d (the rigid motion; no simulation).
    'paper': the paper's guess -- u_rigid = z_d' applied to the arm with E = 1.2e9 Pa
             in a forward simulation, its states sampled on the grid.
    'coarse': mesh continuation for ANCF meshes finer than COARSE_ELEMENTS: solve on
             the coarse mesh (from the rigid motion, at twice the step up to
             COARSE_STEP_MAX) and interpolate the solution with the element shape
             functions in space and ``spline.resample`` in time.
    'auto': 'coarse' first from COARSE_FIRST_MIN elements on, else 'rigid'; ``solve``
            falls back along ``solve._strategies``.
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
            coarse = solve(replace(problem, model=coarse_model, step=hc, pre=pre, post=post,
                                   guess='rigid', progress=None, estimate_condition=False,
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
