"""Batch forward simulation: input samples in, a Result out (the ``.npz`` contract).

The simulation starts at the first input sample time t[0] (= T0 of a solver
result) and runs to ``t_end`` with the input rebuilt by ``InputSignal``; after the last
sample a velocity input is 0 and a torque input holds the holding torque of the rest at
the final desired output (0 without gravity; the last sample where no z_d is given). A velocity-controlled actuator is an ideal velocity source:
Gamma(q(t)) = Gamma(q0) + int_{T0}^t u ds is imposed at position level, which the
integrator treats as a rheonomic constraint (see ``integrator``).
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import ParameterError
from ..params import check_progress, finite_number, real_array, whole_number
from ..models.base import MultibodyModel
from ..resources import refuse_beyond_free_memory
from ..results import Result
from .inputs import InputSignal
from . import integrator
from .integrator import Simulator, default_step


#: longest simulation, in integrator steps (both runs of ``extrapolate`` counted): at
#: 0.1-0.3 ms a step on the ANCF arm that is minutes of wall time already (before the
#: limit, --step 1e-7 ran for hours); the Simulator's own limit for one run
MAX_STEPS = integrator.MAX_STEPS


def check_steps(model: MultibodyModel, steps: int, h: float, t0: float, t_end: float,
                extrapolate: bool):
    """Refuse a run of ``steps`` integrator steps of h (both runs of ``extrapolate``
    counted) above MAX_STEPS, or one whose stored states (q and v at every step, four
    times n doubles with the Result's copies) would not fit in the free memory, before
    its grid is built (ParameterError, MemoryLimitError), naming what to change."""
    if steps > MAX_STEPS:
        need = h * steps / MAX_STEPS
        # a step above the largest allowed is no advice (1e+294 s was offered for t_end 1e300)
        fix = (f'give a step of at least {need:.2g} s or an earlier t_end' if need <= 0.1
               else f'give an earlier t_end (at most {t0 + MAX_STEPS * 0.1:.3g} s with the '
                    'largest step, 0.1 s)')
        raise ParameterError(
            f'the simulation from {t0:g} to t_end = {t_end:g} s needs {steps:.3g} steps of '
            f'{h:.3g} s{" (with the half-step run of extrapolate)" if extrapolate else ""}, '
            f'more than {MAX_STEPS:.0e}: {fix}')
    refuse_beyond_free_memory('the simulation', 8 * 4 * model.n * steps,
                              f'{steps} steps of {h:.3g} s, {model.n} coordinates',
                              'give a larger step, fewer elements or an earlier t_end')


def _desired_output(z_d, m, t0):
    """z_d as a callable t (K,) -> (K, m): callable (checked at t0), (t, z) samples (t
    (K,) finite and increasing, z (K,) or (K, m) finite), or None; ParameterError naming
    z_d otherwise."""
    if z_d is None:
        return z_d
    if callable(z_d):
        try:
            z0 = np.asarray(z_d(np.array([t0])), dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f'z_d(t) failed at t0 = {t0:g} s: {exc}') from None
        if z0.shape != (1, m) or not np.all(np.isfinite(z0)):
            raise ParameterError(f'z_d(t) must return finite values of shape (K, {m}) for '
                                 f'times (K,), got {z0!r} at t0 = {t0:g} s')
        return z_d
    try:
        tz, zz = z_d
    except (TypeError, ValueError):
        raise ParameterError('z_d must be a callable or a pair (t (K,), z (K, m))') from None
    tz, zz = real_array('z_d times', tz, 's'), real_array('z_d values', zz, 'rad')
    if tz.ndim != 1 or tz.size < 1 or zz.shape[:1] != tz.shape or zz.ndim > 2:
        raise ParameterError(f'z_d samples must be t (K,) and z (K,) or (K, {m}) with K >= 1, '
                             f'got shapes {tz.shape} and {zz.shape}')
    zz = zz.reshape(tz.size, -1)
    if zz.shape[1] != m:
        raise ParameterError(f'z_d has {zz.shape[1]} columns, the model has m = {m} outputs')
    if not (np.all(np.isfinite(tz)) and np.all(np.isfinite(zz))):
        raise ParameterError('z_d samples must be finite')
    if np.any(np.diff(tz) <= 0.0):
        raise ParameterError('z_d sample times must be strictly increasing')

    def f(t):   # linear between samples, held constant outside
        t = np.atleast_1d(t)
        return np.stack([np.interp(t, tz, zz[:, i]) for i in range(m)], axis=-1)
    return f


#: the most beam shapes a Result stores, and the most points drawn along an element
MAX_SHAPE_SAMPLES = 100_000
MAX_POINTS_PER_ELEMENT = 1000
#: ``progress`` is called this many times over a run (and at its end)
PROGRESS_CALLS = 200


def _integrate(sim: Simulator, t, drive, velocity: bool, progress=None, done=0.0, share=1.0):
    """Step ``sim`` through the grid t (K+1,); (Q, V, TAU, GAM) at every grid time and the
    wall time [s]. ``progress(stage, fraction)``, if given, is told the fraction
    done + share * (steps taken / K) about PROGRESS_CALLS times."""
    k = t.size - 1
    every = max(1, k // PROGRESS_CALLS)
    n, m = sim.model.n, sim.model.m
    Q, V = np.empty((k + 1, n)), np.empty((k + 1, n))
    TAU, GAM = np.empty((k + 1, m)), np.zeros((k + 1, m))
    Q[0], V[0], TAU[0] = sim.q, sim.v, sim.tau
    if velocity:
        GAM[0] = sim.gamma_ref
    wall = time.perf_counter()
    for i in range(1, k + 1):
        sim.run(t[i], drive)
        Q[i], V[i], TAU[i] = sim._H[0], sim._H[1], sim.tau
        if velocity:
            GAM[i] = sim._gref
        if progress is not None and (i % every == 0 or i == k):
            progress('simulate', done + share * i / k)
    return (Q, V, TAU, GAM), time.perf_counter() - wall


def richardson(coarse, fine):
    """Richardson extrapolation of a second-order method: (4 X_{h/2} - X_h) / 3 at the
    coarse grid, for each pair of arrays (K+1, ...) and (2K+1, ...). It cancels the
    O(h^2) term of the global error (generalized-alpha: the period error of the
    modes), leaving O(h^3) in general; measured O(h^4) on the two-link arm for
    rho_inf = 0.9 and 1 (test_simulation.py)."""
    return tuple((4.0 * f[::2] - c) / 3.0 for c, f in zip(coarse, fine))


def simulate(model: MultibodyModel, t_u, u, t_end, interpolation='simpson', step=None,
             q0=None, z_d=None, v0=None, rho_inf=0.9, tol=1e-8, shape_samples=200,
             points_per_element=5, extrapolate=False, progress=None) -> Result:
    """Simulate ``model`` driven by samples (t_u (K,), u (K, m)) from t_u[0] to t_end.

    ``interpolation``: 'simpson' | 'linear' | 'zoh' (see ``InputSignal``).
    ``step``: internal step [s] (default ``default_step(model)``), used uniformly.
    ``q0``: start configuration (default: equilibrium of z_d(t_u[0]), or of 0).
    ``z_d``: desired output, a callable or samples (t, z) (held after their end);
    None: the start output held (then z - z_d is the motion itself).
    ``extrapolate``: also integrate with step/2 and return the Richardson
    extrapolation (``richardson``) on the step grid; ``meta['simulation']`` then
    holds ``output_error_estimate`` = max |z_{h/2} - z_h| / 3 [rad], the estimated
    error of the step/2 run (the extrapolated one is smaller).
    ``progress(stage, fraction)``: called with the fraction of the steps done, about
    PROGRESS_CALLS times a run (the CLI's progress line).
    Returns a Result on the step grid: q are the coordinates (ANCF: absolute nodal
    coordinates e), u the interpolated input, extras 'tau' (actuator effort),
    'gamma' (actuated coordinate, velocity input), and for models with a centre line
    'shapes' (S, P, 2) at 'shapes_t' (S,) (about ``shape_samples`` instants).
    Raises SimulationError on Newton failure or a non-finite state.
    """
    if not isinstance(model, MultibodyModel):
        raise ParameterError(f'model must be a MultibodyModel (e.g. AncfManipulator(...), '
                             f'TwoArm()), got {model!r}')
    signal = InputSignal(t_u, u, interpolation)
    if signal.m != model.m:
        raise ParameterError(f'input has {signal.m} columns, the model has m = {model.m} inputs')
    t0 = signal.t0
    t_end = finite_number('t_end', t_end, 's')
    if not t_end > t0:
        raise ParameterError(f't_end must be > the first input time {t0:g} s, got {t_end!r}')
    if not isinstance(extrapolate, (bool, np.bool_)):
        raise ParameterError(f'extrapolate must be True or False, got {extrapolate!r}')
    # checked before the run, not after it (points_per_element = 1e7 asked for 45 GiB
    # once the integration was done)
    shape_samples = whole_number('shape_samples', shape_samples, 0, MAX_SHAPE_SAMPLES)
    points_per_element = whole_number('points_per_element', points_per_element, 1,
                                      MAX_POINTS_PER_ELEMENT)
    check_progress(progress)
    zfun = _desired_output(z_d, model.m, t0)
    if model.input_kind == 'torque':
        # after the last sample a torque input holds the holding torque of the rest at
        # the final desired output (0 without gravity), or its last sample where no z_d
        # is given; a velocity input is 0 (the joint stops). u = 0 under gravity let the
        # two-link arm fall by 180 deg; the last sample, off that torque by a cut
        # post-actuation, let it creep on (a review: 85.6 deg after 60 s).
        after = ('last' if zfun is None else
                 model.static_state(zfun(np.array([signal.t_last]))[0])[1][model.nc:])
        signal = InputSignal(t_u, u, interpolation, after=after)
    if q0 is None:
        q0 = model.equilibrium(zfun(np.array([t0]))[0] if zfun else np.zeros(model.m))

    def start(h):
        sim = Simulator(model, step=h, rho_inf=rho_inf, tol=tol)
        sim.reset(q0, v0, t0, u0=signal(np.array([t0]))[0],
                  du0=signal.derivative(np.array([t0]))[0])
        return sim

    sim = start(step)
    k = max(1, int(np.ceil((t_end - t0) / sim.h - 1e-9)))
    check_steps(model, 3 * k if extrapolate else k, sim.h, t0, t_end, extrapolate)
    # the fine grid (every other point is the step grid) when extrapolating
    kk = 2 * k if extrapolate else k
    tt = t0 + (t_end - t0) * np.arange(kk + 1) / kk
    tt[-1] = t_end
    t = tt[::2] if extrapolate else tt
    # the drive at every grid time in one vectorised call; exact off the grid
    if sim.velocity:
        g0 = sim.gamma_ref
        table = g0 + signal.integral(tt)

        def exact(s):
            return g0 + signal.integral(np.array([s]))[0]
    else:
        table = signal(tt)

        def exact(s):
            return signal(np.array([s]))[0]
    lookup = {float(s): row for s, row in zip(tt, table)}

    def drive(s):
        row = lookup.get(float(s))
        return exact(s) if row is None else row

    # with extrapolate the half-step run takes two thirds of the steps
    states, wall = _integrate(sim, t, drive, sim.velocity, progress,
                              share=1.0 / 3.0 if extrapolate else 1.0)
    stats = dict(sim.stats)
    estimate = None
    if extrapolate:
        half = start((t_end - t0) / kk)
        fine, wall_fine = _integrate(half, tt, drive, sim.velocity, progress,
                                     done=1.0 / 3.0, share=2.0 / 3.0)
        estimate = float(np.abs(model.output(fine[0][::2]) - model.output(states[0])).max() / 3)
        states = richardson(states, fine)
        wall += wall_fine
        stats = {key: stats[key] + half.stats[key] for key in stats}
    Q, V, TAU, GAM = states

    z = model.output(Q)
    zd = zfun(t) if zfun else np.broadcast_to(z[0], z.shape).copy()
    extras = {'tau': TAU}
    if sim.velocity:
        extras['gamma'] = GAM
    if hasattr(model, 'centreline'):
        every = max(1, int(np.ceil((k + 1) / max(1, int(shape_samples)))))
        idx = np.arange(0, k + 1, every)
        extras['shapes'] = model.centreline(Q[idx], points_per_element)
        extras['shapes_t'] = t[idx]
    meta = {'kind': 'simulation', 'model': model.describe(),
            'simulation': {'t0': t0, 't_end': t_end, 'step': (t_end - t0) / k,
                           'rho_inf': sim.rho_inf, 'tol': sim.tol,
                           'interpolation': signal.kind,
                           'interpolation_requested': interpolation,
                           'input_last_time': signal.t_last, 'wall_time_s': wall,
                           'real_time_factor': (t_end - t0) / wall if wall > 0 else None,
                           'extrapolate': bool(extrapolate),
                           'output_error_estimate': estimate, **stats}}
    return Result(t=t, u=signal(t), q=Q, v=V, z=z, z_d=zd, meta=meta, extras=extras)


__all__ = ['simulate', 'richardson', 'Simulator', 'default_step', 'InputSignal']
