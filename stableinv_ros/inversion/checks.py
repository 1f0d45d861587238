"""Checks on a stable-inversion request and its solution, and the explanations of failures.

* before Newton: ``check_rate_bound`` refuses an actuator limit no feedforward can meet,
  ``check_memory`` a grid whose factor would not fit in the machine's free memory;
* after Newton: ``check_regular`` (the inverse model stays away from its singularity),
  ``check_smooth`` (no spurious zig-zag solution, ``SpuriousSolutionError``);
* ``explain_divergence``: the cause of a divergence and what to change (README
  "Hopeless requests").
"""
from __future__ import annotations

import numpy as np

from typing import TYPE_CHECKING

from ..errors import (ActuatorLimitError, DivergenceError, MemoryLimitError,
                      SingularInverseError, SpuriousSolutionError)
from ..resources import refuse_beyond_free_memory
from .collocation import SimpsonGrid
from .inverse_model import InverseModel
from .newton import EARLY_STOP_CORRECTION, uses_structured_factor

if TYPE_CHECKING:
    from .problem import Problem

#: the velocity-input pre-check refuses u_max below this fraction of the mean joint
#: rate |Gamma(Tf) - Gamma(T0)| / (Tf - T0), a lower bound of max |u_ffw| (the margin
#: covers states at T0/Tf that are only near the rest, 'original' BCs, centre modes)
RATE_BOUND_MARGIN = 0.95


def _request(z_d) -> str:
    d = z_d.describe()
    deg = lambda v: ', '.join(f'{x:.4g}' for x in np.atleast_1d(v))
    if d.get('kind') == 'waypoints':
        return (f"waypoints {deg(d['waypoints_deg'])} deg in {d['tf'] - d['t0']:g} s")
    what = 'samples ' if d.get('kind') == 'samples' else ''
    return (f"{what}{deg(d['z_start_deg'])} -> {deg(d['z_end_deg'])} deg in "
            f"{d['tf'] - d['t0']:g} s")


def explain_divergence(exc: DivergenceError, problem: Problem, start: str) -> DivergenceError:
    """DivergenceError with the cause and what to change (README "Hopeless requests").

    The first Newton correction is the inverse linearised about the initial guess.
    When it changes the states by more than EARLY_STOP_CORRECTION times their size
    (RMS) and Newton then diverges, the request is far outside the range where any
    guess near the rigid motion helps: it is marked ``infeasible`` and ``solve``
    tries no other guess.
    """
    rep = exc.report
    first = rep.correction[0] if rep is not None and rep.correction else float('nan')
    label = {'rigid': 'rigid motion', 'paper': "paper's stiff-arm guess",
             'coarse': 'coarse-mesh solution',
             'quasi-static': 'quasi-static guess'}.get(start, start)
    if first > EARLY_STOP_CORRECTION:
        msg = (f'{exc}. Its first correction, the inverse linearised about the {label}, '
               f'changes the states by {first:.3g} times their size (RMS over q, v): the '
               f'request ({_request(problem.z_d)}) is too fast or too large for the arm, '
               'far outside the range of a solution near the rigid motion; ask for a longer '
               'duration or a smaller motion')
        infeasible = True
    else:
        others = [g for g in getattr(problem.model, 'initial_guesses', ('rigid',))
                  if g not in ('rigid', start)]
        other = (' (' + ' or '.join(f"guess='{g}'" for g in others) + ')' if others else '')
        msg = (f'{exc}; from the {label} Newton cannot reach a solution: try another '
               f'initial guess{other}, a longer pre/post-actuation, or a slower or smaller '
               f'motion than {_request(problem.z_d)}')
        infeasible = False
    return DivergenceError(msg, exc.history, exc.last, reason=exc.reason, report=rep,
                           infeasible=infeasible)


#: peak memory of a solve per interval, in doubles: PEAK_NX2 nx^2 + PEAK_NX nx (the
#: structured factor's staircase blocks, the block buffer and the condensed rows; measured
#: peak RSS over the import baseline per interval: N = 4 0.46 MB, N = 10 1.65 MB, N = 20
#: 5.8 MB, against 0.57, 2.1 and 6.3 MB from this)
PEAK_NX2 = 5
PEAK_NX = 300
#: SuperLU's L + U entries per interval over nx^2 (natural order, the fill of the band):
#: measured 3.6 on the two-link arm (177 a interval at nx = 7), 2.3 on the ANCF arm N = 4
SUPERLU_FILL = 3.6
#: scipy's SuperLU sizes its arrays in bytes with a C int: the two-link arm at 1.01e6
#: intervals (1.8e8 entries predicted) printed "Not enough memory" after 19 s with 10 GiB
#: free; 1.35e8 entries (7.6e5 intervals) solved. Refused above this many predicted.
SUPERLU_MAX_ENTRIES = 1.5e8


def check_memory(problem: Problem, inv: InverseModel, grid: SimpsonGrid,
                 shortest: bool = False):
    """Refuse a grid whose solve would not fit in the free memory (MemoryLimitError),
    before anything of its size is built: a larger step, fewer elements or a shorter
    horizon are named with the estimate. ``shortest``: ``grid`` is the shortest the
    request can have, an automatic pre/post not counted yet (the check before the
    zero dynamics)."""
    need = 8 * (grid.K + 1) * (PEAK_NX2 * inv.nx ** 2 + PEAK_NX * inv.nx)
    elements = getattr(problem.model, 'N', None)
    mesh = f', {elements} elements' if elements is not None else ''
    auto = [name for name in ('pre', 'post') if getattr(problem, name) < 0]
    not_yet = (f', without the automatic {" and ".join(auto)}' if shortest and auto else '')
    detail = (f'{grid.K:.4g} intervals of step {grid.h:g} s over T0..Tf = {grid.T0:.6g}..'
              f'{grid.Tf:.6g} s{not_yet}, {inv.nx} unknowns a point{mesh}')
    advice = 'give a larger step, fewer elements, or a shorter duration or pre/post'
    refuse_beyond_free_memory('this request' + (' (at least)' if not_yet else ''), need,
                              detail, advice)
    entries = SUPERLU_FILL * inv.nx ** 2 * grid.K
    if not uses_structured_factor(inv.nx) and entries > SUPERLU_MAX_ENTRIES:
        raise MemoryLimitError(f'this request{" (at least)" if not_yet else ""} needs about '
                               f'{entries:.2g} LU entries in SuperLU ({detail}), more than '
                               f'the {SUPERLU_MAX_ENTRIES:.2g} its 32-bit sizes hold: {advice}')


def check_rate_bound(problem: Problem, inv: InverseModel, grid: SimpsonGrid):
    """Refuse an actuator limit that no velocity-input feedforward can meet, before Newton.

    For a velocity input u = d/dt Gamma the mean of u over [T0, Tf] is
    (Gamma(Tf) - Gamma(T0)) / (Tf - T0), and the arm rests at T0 and Tf, so
    max |u_ffw| >= |Gamma_eq(z_f) - Gamma_eq(z_0)| / (Tf - T0): a true lower bound
    (the rigid input's peak |z_d'| is none: the flexible arm's u_ffw peak is lower).
    A limit below RATE_BOUND_MARGIN times it raises ActuatorLimitError right away;
    limits above it are checked on the solution.
    """
    if not problem.u_max > 0 or problem.model.input_kind != 'velocity':
        return
    model, z_d = inv.model, problem.z_d
    z0, zf = np.atleast_1d(z_d.z0).astype(float), np.atleast_1d(z_d.zf).astype(float)
    q_rest = np.stack([inv.equilibrium_point(z0)[:inv.n], inv.equilibrium_point(zf)[:inv.n]])
    gamma = model.actuated_coordinate(q_rest)[0]
    # the joint turns with the output (unwrapped); the rest angles may differ from z by
    # a constant offset, which atan2 may have wrapped
    dz = zf - z0
    dgamma = gamma[1] - gamma[0]
    dgamma = dz + (dgamma - dz + np.pi) % (2.0 * np.pi) - np.pi
    bound = float(np.abs(dgamma).max() / (grid.Tf - grid.T0))
    if problem.u_max < RATE_BOUND_MARGIN * bound:
        raise ActuatorLimitError(
            f'the trajectory is too fast for the actuator: the joint must turn by '
            f'{np.degrees(np.abs(dgamma).max()):.4g} deg between T0 = {grid.T0:.3f} s and '
            f'Tf = {grid.Tf:.3f} s, so |u_ffw| averages at least {bound:.4g} rad/s there, '
            f'u_max = {problem.u_max:g} rad/s (found before solving); ask for a longer '
            'duration or a smaller motion')


#: a u_ffw whose second difference on the grid exceeds this fraction of its peak
#: (or ZIGZAG_FACTOR times that of z_d' on the same grid, for coarse grids) zig-zags:
#: good solutions measured 0.002-0.008 at h = 0.01 s, a spurious one ~2
ZIGZAG_RATIO = 0.1
ZIGZAG_FACTOR = 5.0
#: a u_ffw whose peak is below this (in the input's SI unit: rad/s or N m) commands
#: nothing: it is not tested for zig-zag, and Newton measures changes of u_ffw against
#: it, not against the peak (the arm held at rest, z_start = z_end, has u_ffw = 0 up to
#: Newton's round-off, whose relative changes and second differences are ~1)
INPUT_FLOOR = 1e-9


def check_smooth(u: np.ndarray, t: np.ndarray, z_d):
    """Raise ConvergenceError for a spurious discrete solution with a zig-zagging u.

    The Hermite-Simpson scheme admits modes that alternate between grid points
    (numerics notes Sec. 4); Newton can converge to a solution carrying one. Its
    u_ffw would even track in a simulation that integrates u, yet it is no
    feedforward a real actuator should get. The measure is the largest second
    difference of u relative to its peak; on coarse grids a smooth signal has a
    large one too, so the limit is the larger of ZIGZAG_RATIO and ZIGZAG_FACTOR
    times the same measure for the desired velocity z_d' on the grid. A u_ffw of at
    most INPUT_FLOOR is no command and passes.
    """
    def roughness(x):
        peak = np.abs(x).max()
        return float(np.abs(np.diff(x, 2, axis=0)).max() / peak) if peak > 0 else 0.0

    if u.shape[0] < 3 or np.abs(u).max() <= INPUT_FLOOR:
        return
    ratio = roughness(u)
    limit = max(ZIGZAG_RATIO, ZIGZAG_FACTOR * roughness(z_d(t, 1)))
    if ratio > limit:
        raise SpuriousSolutionError(
            f'Newton converged to a spurious solution: u_ffw zig-zags between grid points '
            f'(second difference {ratio:.0%} of its peak, limit {limit:.0%}); try '
            "another initial guess (guess='coarse' or 'paper') or horizon")


def check_regular(inv: InverseModel, t, Pts, ratio: float = 0.05):
    """Raise SingularInverseError where the inverse model is (nearly) singular.

    For the acceleration-level form the input gain of the servo constraint,
    H M^-1 B (paper: the coupling matrix of the relative degree), must stay away
    from zero; we require at least ``ratio`` of its value at rest.
    """
    if inv.level != 'acceleration' or inv.m != 1:
        return
    model = inv.model
    q = Pts[:, :inv.n]

    def gain(qq):
        M = model.mass_matrix(qq)
        B = model.input_matrix(qq)
        H = model.output_jacobian(qq)
        x = np.linalg.solve(M, B)
        return np.einsum('kmi,kij->km', H, x)[:, 0]

    g = gain(q)
    g0 = gain(model.equilibrium(inv.z_d.z0)[None, :])[0]
    bad = np.abs(g) < ratio * abs(g0)
    if np.any(bad):
        k = int(np.argmax(bad))
        where = getattr(model, 'singular_beta', None)
        hint = (f' (for this two-link arm as |beta| approaches {np.degrees(where):.1f} deg)'
                if where is not None else '')
        raise SingularInverseError(
            f'the inverse model is singular near t = {t[k]:.3f} s: the input gain H M^-1 B '
            f'fell to {abs(g[k] / g0):.1%} of its value at rest{hint}; ask for a slower or '
            'smaller motion')
