"""Robustness of a feedforward to model error: stable inversion against input shaping.

The study (README "Robustness") applies each feedforward, designed on the
*nominal* arm, to a plant whose parameters are off, and measures the tracking:

* stable inversion on the nominal arm with 4 and 10 elements (``SI4``, ``SI10``);
* the rigid input u = z_d' (``rigid``), which needs no model;
* the rigid input through the ZV, ZVD and EI shapers (``shaping``) designed on the
  nominal arm's first bending frequency f1 and its modal damping ratio
  zeta1 = alpha / (2 w1) + beta w1 / 2 (Rayleigh damping), with the actuator held
  (a velocity source clamps the joint, so the clamped modes are the ones excited).

Mismatches, each simulated on a plant with ``plant_elements`` (10) elements:

* stiffness: the plant's first bending frequency off by a ratio r = f_plant / f1,
  i.e. E_plant = r^2 E (the input-shaping literature draws its sensitivity curves
  over r; 'E off by x %' is r = sqrt(1 + x));
* payload: the plant's tip mass off by a fraction of the nominal one (a nominal arm
  without payload gets tip_mass = PAYLOAD_NOMINAL_RATIO beam masses for this sweep).

Figures per run [deg, s]: ``max_error_motion_deg`` = max |z - z_d| for t <= tf (the
shaped inputs lag z_d by design: reported, not hidden); ``residual_deg`` = max
|z - z_d(tf)| after the command ends (tf, or tf + the shaper's length);
``settling_time_s`` = from the first motion of the command (T0 for stable
inversion's pre-actuation) to the last time |z - z_d(tf)| exceeds SETTLE_BAND_DEG
(None: not settled within the simulated window).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError
from .params import finite_number, real_array
from .results import output_error

METHODS = ('SI4', 'SI10', 'rigid', 'ZV', 'ZVD', 'EI')
SETTLE_BAND_DEG = 0.05
#: a nominal arm without payload gets this many beam masses as the payload sweep's nominal
PAYLOAD_NOMINAL_RATIO = 0.5
#: the default sweeps: frequency ratio r and payload change
FREQUENCY_RATIOS = (0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 0.98, 1.0, 1.02, 1.05, 1.1, 1.15, 1.2,
                    1.25, 1.3)
PAYLOAD_CHANGES = (-0.5, -0.4, -0.3, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
#: a run counts as settled only if it stays in the band for this many nominal periods
#: before the window ends (the undamped arm's residual beats between modes)
SETTLE_PERIODS = 2.0
#: differences below these count as a tie in ``crossing`` (about the plant
#: simulation's own error at SIM_STEP, and one input step)
TIE = {'residual_deg': 5e-3, 'max_error_motion_deg': 5e-3, 'settling_time_s': 1e-2}
#: integrator step of the plant: 2.5 ms keeps the rigid input's large residual
#: oscillation within 0.01 deg (benchmarks/simulate_ancf.py)
SIM_STEP = 2.5e-3
INPUT_STEP = 1e-3


@dataclass
class Feedforward:
    """One method's command: samples (t, u) from its first time, and when it ends."""

    name: str
    t: np.ndarray
    u: np.ndarray
    t_end: float                 # last time the command moves the joint [s]
    interpolation: str = 'linear'
    info: dict = field(default_factory=dict)


def first_bending_mode(model):
    """(f1 [Hz], zeta1) of the held arm (actuator locked) at rest at z = 0."""
    from .models.ancf.modes import first_of_kind, held_modes

    f1 = first_of_kind(held_modes(model, count=12), 'bending')
    w1 = 2.0 * np.pi * f1
    zeta = model.alpha_M / (2.0 * w1) + model.beta_K * w1 / 2.0
    return f1, float(min(zeta, 0.99))


def _check_trajectory(z_d):
    from .trajectories import TRAJECTORIES
    if not isinstance(z_d, TRAJECTORIES):
        raise ParameterError(f'z_d must be a trajectory (RestToRest, Waypoints or '
                             f'SampledTrajectory), got {z_d!r}')


def _check_start(z_d, t_start) -> float:
    """t_start: finite, at most the start of the motion (a command starts before it)."""
    _check_trajectory(z_d)
    t = finite_number('t_start', t_start, 's')
    if t > z_d.t0:
        raise ParameterError(f't_start must be <= the start of the motion, t0 = {z_d.t0:g} '
                             f's, got {t_start!r}')
    return t


def stable_inversion(values: dict, elements: int, z_d) -> Feedforward:
    """u_ffw of the nominal arm with ``elements`` elements (``values``: params.py names)."""
    from .inversion.solve import problem_from_params, solve

    _check_trajectory(z_d)
    if not isinstance(values, dict):
        raise ParameterError(f'values must be a dict of params.py names, got {values!r}')
    v = {**values, 'elements': elements, 'model': 'ancf'}
    res = solve(problem_from_params(v, samples=z_d if v.get('trajectory') == 'samples'
                                    else None))
    return Feedforward(f'SI{elements}', res.t, res.u, float(z_d.tf), 'simpson',
                       {'solve_time_s': res.meta['solve_time_s'], 'pre_s': res.meta['pre'],
                        'post_s': res.meta['post']})


def rigid(z_d, t_start: float) -> Feedforward:
    """u = z_d' on [t_start, tf]: zero before t0."""
    from .models.rigid_beam import RigidBeamInverse

    t_start = _check_start(z_d, t_start)
    t, u = RigidBeamInverse(z_d).samples(t_start, z_d.tf, step=INPUT_STEP)
    return Feedforward('rigid', t, u, float(z_d.tf))


def shaped(z_d, t_start: float, shaper) -> Feedforward:
    """The rigid input through ``shaper``, evaluated exactly (``Shaper.apply_function``)."""
    from .models.rigid_beam import RigidBeamInverse
    from .shaping import MAX_SAMPLES, Shaper

    t_start = _check_start(z_d, t_start)
    if not isinstance(shaper, Shaper):
        raise ParameterError(f'shaper must be a Shaper (e.g. shaping.zv(f_hz)), got {shaper!r}')
    u_rigid = RigidBeamInverse(z_d)
    t_end = z_d.tf + shaper.duration
    k = (t_end - t_start) / INPUT_STEP
    if k > MAX_SAMPLES:     # zv(1e-6 Hz) lasts 5e5 s: 5e8 samples, it hung
        raise ParameterError(f'the shaped command would have {k:.3g} samples of {INPUT_STEP:g} '
                             f's (the shaper lasts {shaper.duration:.4g} s), more than '
                             f'{MAX_SAMPLES:.0e}: check the shaper frequency')
    k = int(np.ceil(k))
    t = np.linspace(t_start, t_start + k * INPUT_STEP, k + 1)
    u = shaper.apply_function(u_rigid)(t)
    return Feedforward(shaper.name.upper(), t, np.asarray(u).reshape(t.size, -1), float(t_end),
                       info={'shaper_duration_s': float(shaper.duration),
                             'amplitudes': np.asarray(shaper.amplitudes).tolist(),
                             'times_s': np.asarray(shaper.times).tolist()})


def figures(sim, z_d, ff: Feedforward, f1_hz: float) -> dict:
    """max error during the motion, residual after the command, settling time (None
    when not in the band for SETTLE_PERIODS periods of f1 before the window ends)."""
    error = np.degrees(output_error(sim.z[:, 0], z_d(sim.t)[:, 0]))
    zf = z_d(np.array([z_d.tf]))[0, 0]
    during = sim.t <= z_d.tf
    after = sim.t >= ff.t_end
    dev = np.degrees(np.abs(output_error(sim.z[:, 0], zf)))
    if not after.any():
        raise ValueError(f'the simulation ends at {sim.t[-1]:g} s, before the command does '
                         f'({ff.t_end:g} s): no residual to measure')
    moving = np.flatnonzero(np.abs(ff.u).max(axis=1) > 1e-9 * max(np.abs(ff.u).max(), 1e-300))
    t_first = float(ff.t[moving[0]]) if moving.size else float(ff.t[0])
    outside = np.flatnonzero((dev > SETTLE_BAND_DEG) | (sim.t < z_d.t0))
    t_in = float(sim.t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < sim.t.size \
        else (float(sim.t[0]) if not outside.size else np.inf)
    settle = t_in - t_first if t_in <= sim.t[-1] - SETTLE_PERIODS / f1_hz else None
    return {'max_error_motion_deg': float(np.abs(error)[during].max()),
            'residual_deg': float(dev[after].max()),
            'settling_time_s': settle, 'first_motion_s': t_first,
            'command_end_s': ff.t_end}


@dataclass
class RobustnessStudy:
    """Results of ``robustness_study``: rows of dicts (sweep, mismatch, method, figures)."""

    nominal: dict
    f1_hz: float
    zeta1: float
    rows: list
    feedforwards: dict
    wall_time_s: float = 0.0
    traces: dict = field(default_factory=dict)   # (sweep, mismatch, method) -> (t, z, z_d)

    def table(self, sweep: str, metric: str) -> tuple[list, dict]:
        """(mismatches, {method: values}) of one metric over one sweep."""
        xs = sorted({r['mismatch'] for r in self.rows if r['sweep'] == sweep})
        out = {}
        for m in METHODS:
            vals = {r['mismatch']: r[metric] for r in self.rows
                    if r['sweep'] == sweep and r['method'] == m}
            if vals:
                out[m] = [vals.get(x) for x in xs]
        return xs, out

    def crossing(self, sweep: str, metric: str, a: str, b: str):
        """Where method ``a``'s metric first exceeds ``b``'s, walking out from nominal
        on each side (linear interpolation between sweep points): (below, above).

        The nominal mismatch itself when ``a`` is already worse there; None when
        ``a`` stays better within the sweep. Worse means by more than TIE[metric]. (None values, 'never settled', count
        as infinitely bad.)
        """
        xs, t = self.table(sweep, metric)
        if a not in t or b not in t:
            return None, None
        nominal = 1.0 if sweep == 'frequency' else 0.0
        tie = TIE.get(metric, 0.0)
        d = np.array([np.inf if p is None else (-np.inf if q is None else p - q - tie)
                      for p, q in zip(t[a], t[b])], dtype=float)
        x = np.array(xs, dtype=float)
        at = np.flatnonzero(np.abs(x - nominal) < 1e-12)
        if at.size and d[at[0]] > 0:
            return nominal, nominal
        out = []
        for idx in (np.flatnonzero(x < nominal)[::-1], np.flatnonzero(x > nominal)):
            prev_x, prev_d = nominal, (float(d[at[0]]) if at.size else -np.inf)
            hit = None
            for i in idx:
                if d[i] > 0:
                    ok = np.isfinite(d[i]) and np.isfinite(prev_d)
                    hit = (prev_x + (x[i] - prev_x) * (-prev_d) / (d[i] - prev_d)
                           if ok else float(x[i]))
                    break
                prev_x, prev_d = float(x[i]), float(d[i])
            out.append(hit)
        return tuple(out)

    def as_dict(self) -> dict:
        cross = {}
        ran = {r['method'] for r in self.rows}
        for metric in ('residual_deg', 'max_error_motion_deg', 'settling_time_s'):
            for sweep in ('frequency', 'payload'):
                for si in ('SI4', 'SI10'):
                    # only methods that ran ('none / none' was printed for SI vs ZVD when
                    # neither was asked for)
                    if {si, 'ZVD'} <= ran and any(r['sweep'] == sweep for r in self.rows):
                        lo, hi = self.crossing(sweep, metric, si, 'ZVD')
                        cross[f'{si}_vs_ZVD_{metric}_{sweep}'] = {'below': lo, 'above': hi}
        return {'nominal': self.nominal, 'f1_hz': self.f1_hz, 'zeta1': self.zeta1,
                'settle_band_deg': SETTLE_BAND_DEG, 'rows': self.rows,
                'feedforwards': {k: {'t_end_s': f.t_end, **f.info}
                                 for k, f in self.feedforwards.items()},
                'crossings_vs_ZVD': cross, 'wall_time_s': self.wall_time_s}

    def format(self) -> str:
        lines = [f"nominal arm: E = {self.nominal['youngs_modulus']:.4g} Pa, tip mass "
                 f"{self.nominal['tip_mass']:.4g} kg; first bending mode f1 = "
                 f"{self.f1_hz:.4f} Hz, zeta1 = {self.zeta1:.3g}; settled = within "
                 f"{SETTLE_BAND_DEG:g} deg"]
        for sweep, label in (('frequency', 'plant f1 / nominal f1'),
                             ('payload', 'plant tip mass change')):
            if not any(r['sweep'] == sweep for r in self.rows):
                continue
            for metric, unit in (('max_error_motion_deg', 'max |z - z_d| during the motion '
                                  '[deg]'), ('residual_deg', 'residual vibration after the '
                                              'command [deg]'),
                                 ('settling_time_s', 'first motion to settled [s]')):
                xs, t = self.table(sweep, metric)
                lines.append(f'\n{unit}, over {label}:')
                lines.append(f"{'':>8}" + ''.join(f'{x:>8.2f}' for x in xs))
                for m, vals in t.items():
                    cells = ''.join(f"{'  never' if v is None else f'{v:8.3f}'}"
                                    if metric == 'settling_time_s' else f'{v:8.3f}'
                                    for v in vals)
                    lines.append(f'{m:>8}{cells}')
        d = self.as_dict()['crossings_vs_ZVD']
        if d:
            lines.append('\nwhere stable inversion becomes worse than ZVD (mismatch below / '
                         'above nominal; none = not within the sweep):')
        for k, v in d.items():
            fmt = lambda x: 'none' if x is None else f'{x:.3f}'
            lines.append(f"  {k}: {fmt(v['below'])} / {fmt(v['above'])}")
        lines.append(f'wall time {self.wall_time_s:.1f} s')
        return '\n'.join(lines)


def _sequence(name, value) -> list:
    """A list from a list, tuple or array (not a string, a scalar or None)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ParameterError(f'{name} must be a list, got {value!r}')
    return list(value)


def _numbers(name, value) -> list:
    """A list of real numbers (``params.real_array``: a bool, a string or a complex
    number is none)."""
    a = real_array(name, _sequence(name, value))
    if a.ndim != 1:
        raise ParameterError(f'{name} must be a flat list of numbers, got shape {a.shape}')
    return a.tolist()


def _trace_keys(value) -> set:
    """keep_traces: None or pairs (sweep 'frequency' | 'payload', mismatch)."""
    if value is None:
        return set()
    out = set()
    for item in _sequence('keep_traces', value):
        try:
            sweep, mismatch = item
        except (TypeError, ValueError):
            raise ParameterError(f'keep_traces must hold (sweep, mismatch) pairs, got '
                                 f'{item!r}') from None
        if sweep not in ('frequency', 'payload'):
            raise ParameterError(f"keep_traces pairs are ('frequency' or 'payload', a "
                                 f'number), got {item!r}')
        out.add((sweep, finite_number('the mismatch of keep_traces', mismatch)))
    return out


def _plant(nominal: dict, plant_elements: int, **changes):
    from .models.factory import make_model
    return make_model({**nominal, 'model': 'ancf', 'elements': plant_elements, **changes})


#: plants (frequency ratios + payload changes) of one study at most: each costs a
#: simulation of every method (500 ran for minutes before anything was printed)
MAX_CASES = 100


def robustness_study(values: dict | None = None, ratios=FREQUENCY_RATIOS,
                     payload_changes=PAYLOAD_CHANGES, plant_elements=10, t_after=3.0,
                     methods=METHODS, samples=None, keep_traces=(), progress=None):
    """Run the study; ``values``: the nominal arm and trajectory (params.py names).

    ``ratios``: plant f1 / nominal f1 for the stiffness sweep; ``payload_changes``:
    relative tip-mass changes (either may be empty). ``keep_traces``: mismatches
    ((sweep, mismatch) pairs) whose time histories are kept for plots.
    """
    from . import params as P
    from .inversion.evaluate import check_t_after
    from .inversion.solve import trajectory_from_params
    from .models.factory import make_model, model_params
    from .shaping import make_shaper
    from .simulation import simulate

    t_start_clock = time.perf_counter()
    if values is not None and not isinstance(values, dict):
        raise ParameterError(f'values must be a dict of params.py names or None, got {values!r}')
    values = dict(values or {})
    if values.get('model', 'ancf') != 'ancf':
        raise ParameterError(f"the robustness study is of the ANCF arm, got model "
                             f"{values['model']!r}")
    other = [k for k in P.ARM_PARAMS['two_arm'] if k in values
             and k not in P.ARM_PARAMS['ancf']]
    if other:
        raise ParameterError(f'{other[0]!r} is a parameter of the two-link arm; the '
                             'robustness study is of the ANCF arm')
    values['model'] = 'ancf'
    methods = _sequence('methods', methods)
    ratios = _numbers('ratios', ratios)
    payload_changes = _numbers('payload_changes', payload_changes)
    keep_traces = _trace_keys(keep_traces)
    P.check_progress(progress)
    if not len(methods):
        raise ParameterError(f"methods must name at least one of {', '.join(METHODS)}")
    for m in methods:
        if m not in METHODS:
            raise ParameterError(f"methods must be among {', '.join(METHODS)}, got {m!r}")
    plant_elements = dataclasses.replace(P.get('elements'), name='plant_elements').check(
        plant_elements)
    # every run must go on past its command's end, or it has no residual to measure
    t_after = check_t_after(t_after, 'the longest command')
    for r in ratios:
        if not (np.isfinite(r) and 0.2 <= r <= 5.0):
            raise ParameterError(f'frequency ratios must be in [0.2, 5], got {r!r}')
    for c in payload_changes:
        if not (np.isfinite(c) and -1.0 <= c <= 10.0):
            raise ParameterError(f'payload changes must be in [-1, 10], got {c!r}')
    cases = len(ratios) + len(payload_changes)
    if not 1 <= cases <= MAX_CASES:
        raise ParameterError(f'ratios and payload_changes must hold 1 to {MAX_CASES} plants in '
                             f'all, got {cases}' + (' (nothing to study)' if not cases else
                                                    f': each is a {plant_elements}-element '
                                                    'simulation per method'))
    full = P.defaults()
    full.update(P.validate(values))
    nominal = model_params(full, 'ancf')
    z_d = trajectory_from_params(full, samples)
    report = progress or (lambda stage, frac: None)

    def design(arm):
        """The feedforwards designed on the nominal ``arm`` (params dict)."""
        report(f"design (tip mass {arm['tip_mass']:g} kg)", 0.0)
        v = {**full, **arm}
        ffs = {}
        for n in (4, 10):
            if f'SI{n}' in methods:
                ffs[f'SI{n}'] = stable_inversion(v, n, z_d)
        t_start = min([f.t[0] for f in ffs.values()] + [z_d.t0])
        f1, zeta = first_bending_mode(make_model({**v, 'elements': plant_elements}))
        if 'rigid' in methods:
            ffs['rigid'] = rigid(z_d, t_start)
        for name in ('ZV', 'ZVD', 'EI'):
            if name in methods:
                ffs[name] = shaped(z_d, t_start, make_shaper(name.lower(), f1, zeta))
        return ffs, f1, zeta, t_start

    rows, traces = [], {}

    def run(sweep, mismatch, plant, ffs, t_start, t_stop, f1_now):
        for name, ff in ffs.items():
            sim = simulate(plant, ff.t, ff.u, t_stop, interpolation=ff.interpolation,
                           step=SIM_STEP, z_d=z_d, q0=plant.equilibrium(z_d(np.array(
                               [ff.t[0]]))[0]))
            rows.append({'sweep': sweep, 'mismatch': float(mismatch), 'method': name,
                         **figures(sim, z_d, ff, f1_now)})
            if (sweep, float(mismatch)) in keep_traces:
                traces[(sweep, float(mismatch), name)] = (sim.t, sim.z[:, 0],
                                                          z_d(sim.t)[:, 0])

    ffs, f1, zeta, t_start = design(nominal)
    longest = max(f.t_end for f in ffs.values())
    t_stop = longest + t_after
    total = len(ratios) + len(payload_changes)
    for i, r in enumerate(ratios):
        report('frequency sweep', i / max(total, 1))
        run('frequency', r, _plant(nominal, plant_elements,
                                   youngs_modulus=nominal['youngs_modulus'] * r * r),
            ffs, t_start, t_stop, f1)
    feedforwards = dict(ffs)
    if len(payload_changes):
        arm = dict(nominal)
        if arm['tip_mass'] == 0.0:
            beam = arm['density'] * arm['height'] * arm['thickness'] * arm['length']
            arm['tip_mass'] = PAYLOAD_NOMINAL_RATIO * beam
        pffs, pf1, pzeta, pt_start = design(arm) if arm != nominal else (ffs, f1, zeta,
                                                                          t_start)
        feedforwards.update({f'{k}@payload': f for k, f in pffs.items()})
        for j, c in enumerate(payload_changes):
            report('payload sweep', (len(ratios) + j) / max(total, 1))
            run('payload', c, _plant(arm, plant_elements, tip_mass=arm['tip_mass'] * (1 + c)),
                pffs, pt_start, max(f.t_end for f in pffs.values()) + t_after, pf1)
        nominal = {**nominal, 'payload_sweep_tip_mass': arm['tip_mass'],
                   'payload_sweep_f1_hz': pf1, 'payload_sweep_zeta1': pzeta}
    report('done', 1.0)
    return RobustnessStudy(nominal=nominal, f1_hz=f1, zeta1=zeta, rows=rows,
                           feedforwards=feedforwards,
                           wall_time_s=time.perf_counter() - t_start_clock, traces=traces)
