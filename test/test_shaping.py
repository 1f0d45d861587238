"""Input shapers: textbook residual-vibration curves, EI design conditions, a simulated
oscillator as an independent check of V, apply() against exact convolution, errors."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar, root

from stableinv_ros import shaping
from stableinv_ros.errors import ParameterError
from stableinv_ros.shaping import SHAPERS, Shaper, ei, make_shaper, zv, zvd

F = 1.5                      # design frequency [Hz] of most tests
RATIOS = np.array([0.8, 0.9, 1.1, 1.2])     # -20 %, -10 %, +10 %, +20 % frequency error


def _insensitivity(shaper, f, zeta=0.0, v=0.05):
    """Width / f of the frequency band about f where V <= v (edges by brentq)."""
    r = np.linspace(0.3, 3.0, 27001)
    ok = shaper.residual_vibration(r * f, zeta) <= v + 1e-9   # EI touches v at r = 1
    i1 = np.searchsorted(r, 1.0)
    assert ok[i1]
    lo, hi = i1, i1
    while ok[lo - 1]:
        lo -= 1
    while ok[hi + 1]:
        hi += 1

    def g(x):
        return shaper.residual_vibration(x * f, zeta) - v
    return brentq(g, r[hi], r[hi + 1], xtol=1e-14) - brentq(g, r[lo - 1], r[lo], xtol=1e-14)


# -- residual vibration: closed forms of the undamped curves -------------------------
def test_undamped_zv_and_zvd_follow_the_textbook_curves():
    v_zv = zv(F).residual_vibration(RATIOS * F)
    v_zvd = zvd(F).residual_vibration(RATIOS * F)
    assert np.max(np.abs(v_zv - np.abs(np.cos(np.pi * RATIOS / 2)))) < 1e-6
    assert np.max(np.abs(v_zvd - np.cos(np.pi * RATIOS / 2) ** 2)) < 1e-6
    # the figures usually quoted: ZV leaves 15.6 % at 10 % error, ZVD 2.4 %
    assert zv(F).residual_vibration(1.1 * F) == pytest.approx(0.1564, abs=1e-4)
    assert zvd(F).residual_vibration(1.1 * F) == pytest.approx(0.0245, abs=1e-4)


def test_undamped_ei_follows_its_closed_form_curve():
    # symmetric 3-impulse sequence: V(r) = |(1 + V) cos(pi r) / 2 + (1 - V) / 2|
    r = np.linspace(0.2, 1.8, 161)
    for v in (0.02, 0.05, 0.1):
        expected = np.abs((1 + v) / 2 * np.cos(np.pi * r) + (1 - v) / 2)
        assert np.max(np.abs(ei(F, 0.0, v).residual_vibration(r * F) - expected)) < 1e-12


@pytest.mark.parametrize('zeta', [0.0, 0.05, 0.2])
def test_values_at_the_design_frequency(zeta):
    assert zv(F, zeta).residual_vibration(F, zeta) < 1e-12
    assert zvd(F, zeta).residual_vibration(F, zeta) < 1e-12
    for v in (0.02, 0.05, 0.1):
        assert abs(ei(F, zeta, v).residual_vibration(F, zeta) - v) < 1e-12
    # ZVD also has zero slope there: V grows like (df)^2
    s = zvd(F, zeta)
    assert max(s.residual_vibration(F * (1 + 1e-3), zeta),
               s.residual_vibration(F * (1 - 1e-3), zeta)) < 1e-5


def test_residual_vibration_is_vectorised_and_one_for_a_rigid_mode():
    s = ei(F, 0.05)
    f = np.array([[0.5, 1.0], [1.5, 2.0]])
    got = s.residual_vibration(f, 0.05)
    assert got.shape == (2, 2)
    assert np.allclose(got.ravel(), [float(s.residual_vibration(x, 0.05)) for x in f.ravel()],
                       rtol=0, atol=1e-15)
    assert s.residual_vibration(0.0) == pytest.approx(1.0, abs=1e-15)
    # heavy damping over a long shaper: no overflow
    assert np.isfinite(zvd(0.01, 0.9).residual_vibration(np.array([1e3, 1e4]), 0.9)).all()


# -- EI design conditions -------------------------------------------------------------
@pytest.mark.parametrize('zeta', [0.0, 0.05, 0.2])
def test_ei_has_two_zeros_and_a_hump_of_v_tol_at_the_design_frequency(zeta):
    v = 0.05
    s = ei(F, zeta, v)
    # the design's zero frequencies, through the public formula
    x = shaping._ei_undamped(v) if zeta == 0.0 else shaping._ei_damped(zeta, v)
    assert np.max(s.residual_vibration(x[5:] * F, zeta)) < 1e-12
    # and found independently: minimise V^2 near the undamped zeros, r = 1 -+ 0.14
    # (a minimiser locates them to ~sqrt(eps) only, hence 1e-8)
    zeros = []
    for a, b in ((0.70, 0.99), (1.01, 1.40)):
        m = minimize_scalar(lambda r: s.residual_vibration(r * F, zeta) ** 2,
                            bounds=(a, b), method='bounded', options={'xatol': 1e-12})
        assert np.sqrt(m.fun) < 1e-8
        zeros.append(m.x)
    assert zeros == pytest.approx(x[5:], abs=1e-7)
    if zeta == 0.0:
        r_lo = np.arccos(-(1 - v) / (1 + v)) / np.pi
        assert zeros == pytest.approx([r_lo, 2 - r_lo], abs=1e-7)
    # between the zeros V stays below v_tol and peaks at the design frequency
    r = np.linspace(zeros[0], zeros[1], 4001)
    band = s.residual_vibration(r * F, zeta)
    assert band.max() <= v + 1e-12
    assert abs(r[np.argmax(band)] - 1.0) < 1e-3
    h = 1e-4
    up, down = s.residual_vibration(F * (1 + h), zeta), s.residual_vibration(F * (1 - h), zeta)
    assert abs((up - down) / (2 * h)) < 1e-7        # dV/dr = 0 at r = 1


def test_ei_numerical_design_agrees_with_the_closed_form_at_zero_damping():
    v = 0.05
    x = shaping._ei_undamped(v)
    assert np.max(np.abs(shaping._ei_conditions(x, 0.0, v))) < 1e-15
    # the solver, started off the closed form, comes back to it
    sol = root(shaping._ei_conditions, x * (1 + 0.02 * np.sin(np.arange(7.0))),
               args=(0.0, v), method='hybr', tol=1e-15)
    assert np.max(np.abs(sol.x - x)) < 1e-10
    # and the damped branch joins it continuously
    s0, s1 = ei(F, 0.0, v), ei(F, 1e-8, v)
    assert np.max(np.abs(s1.amplitudes - s0.amplitudes)) < 1e-6
    assert np.max(np.abs(s1.times - s0.times)) < 1e-6 / F


def test_ei_refuses_damping_beyond_its_solution_branch():
    assert ei(F, 0.5, 0.05).residual_vibration(F, 0.5) == pytest.approx(0.05, abs=1e-12)
    with pytest.raises(ParameterError, match='zeta'):
        ei(F, 0.95, 0.05)
    with pytest.raises(ParameterError, match='v_tol'):
        ei(F, 0.3, 0.5)


# -- insensitivity, durations, amplitudes -------------------------------------------
def test_insensitivity_at_five_percent():
    v = 0.05
    i_zv, i_zvd, i_ei = (_insensitivity(c(F), F, 0.0, v) for c in (zv, zvd, ei))
    # closed forms of the undamped curves above
    assert i_zv == pytest.approx(4 / np.pi * np.arcsin(v), abs=1e-6)               # 0.0637
    assert i_zvd == pytest.approx(4 / np.pi * np.arcsin(np.sqrt(v)), abs=1e-6)     # 0.2871
    assert i_ei == pytest.approx(2 / np.pi * np.arccos((1 - 3 * v) / (1 + v)), abs=1e-6)  # 0.3993
    # textbook figures (Singhose): ZV ~0.06, ZVD ~0.29, EI ~0.40
    assert i_zv == pytest.approx(0.06, abs=0.005)
    assert i_zvd == pytest.approx(0.28, abs=0.01)
    assert i_ei == pytest.approx(0.40, abs=0.005)
    # zeta = 0.05 (V with the same zeta): every band widens by ~8 %, the ranking and
    # EI / ZVD ~ 1.39 hold (figures measured here, no textbook values to compare)
    d_zv, d_zvd, d_ei = (_insensitivity(c(F, 0.05), F, 0.05, v) for c in (zv, zvd, ei))
    assert d_zv < d_zvd < d_ei
    assert (d_zv, d_zvd, d_ei) == pytest.approx((0.069, 0.312, 0.433), abs=2e-3)
    assert d_ei / d_zvd == pytest.approx(i_ei / i_zvd, rel=0.01)


@pytest.mark.parametrize('zeta', [0.0, 0.05, 0.3])
def test_durations_and_amplitudes(zeta):
    T_d = 1.0 / (F * np.sqrt(1 - zeta ** 2))
    assert zv(F, zeta).duration == pytest.approx(T_d / 2, rel=1e-14)
    assert zvd(F, zeta).duration == pytest.approx(T_d, rel=1e-14)
    assert zvd(F, zeta).times[1] == pytest.approx(T_d / 2, rel=1e-14)
    e = ei(F, zeta)
    if zeta == 0.0:
        assert e.duration == pytest.approx(1 / F, rel=1e-14)
        assert e.times[1] == pytest.approx(0.5 / F, rel=1e-14)
    else:
        # damped EI: the numerical t_3 is within 3 % of the damped period
        assert e.duration == pytest.approx(T_d, rel=0.03)
    for s in (zv(F, zeta), zvd(F, zeta), e):
        assert s.amplitudes.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(s.amplitudes > 0) and s.times[0] == 0.0
        assert np.all(np.diff(s.times) > 0)


def test_registry_and_make_shaper():
    assert set(SHAPERS) == {'zv', 'zvd', 'ei'}
    for name, ctor in SHAPERS.items():
        a, b = make_shaper(name, F, 0.05), ctor(F, 0.05)
        assert a.name == name
        assert np.array_equal(a.amplitudes, b.amplitudes) and np.array_equal(a.times, b.times)
    s = make_shaper('EI', F, 0.0, v_tol=0.1)
    assert s.residual_vibration(F) == pytest.approx(0.1, abs=1e-12)
    with pytest.raises(ParameterError, match="'zv', 'zvd'"):
        make_shaper('zvdd', F)
    with pytest.raises(ParameterError, match='v_tol'):
        make_shaper('zv', F, v_tol=0.1)


# -- an independent check of V: simulate the oscillator ------------------------------
def _residual_amplitude(times, steps, omega, zeta, periods=4):
    """Amplitude at t_n of x - 1 after x'' + 2 zeta omega x' + omega^2 x = omega^2 y,
    y = sum of ``steps`` switched on at ``times``; measured by fitting the free
    response exp(-zeta omega s)(a cos omega_d s + b sin omega_d s), s = t - t_n."""
    wd = omega * np.sqrt(1 - zeta ** 2)
    y = np.cumsum(steps)
    state = np.zeros(2)
    t_end = times[-1] + periods * 2 * np.pi / wd
    edges = list(times) + [t_end]
    for i in range(len(times)):
        def rhs(t, q, yi=y[i]):
            return [q[1], omega ** 2 * (yi - q[0]) - 2 * zeta * omega * q[1]]
        last = i == len(times) - 1
        t_eval = np.linspace(edges[i], t_end, 400) if last else None
        sol = solve_ivp(rhs, (edges[i], edges[i + 1]), state, method='DOP853',
                        rtol=1e-12, atol=1e-14, t_eval=t_eval)
        state = sol.y[:, -1]
    s = sol.t - times[-1]
    basis = np.exp(-zeta * omega * s)[:, None] * np.column_stack([np.cos(wd * s), np.sin(wd * s)])
    (a, b), *_ = np.linalg.lstsq(basis, sol.y[0] - 1.0, rcond=None)
    return np.hypot(a, b)


@pytest.mark.parametrize('name, zeta, ratio', [
    ('zv', 0.0, 1.0), ('zv', 0.0, 1.2), ('zv', 0.1, 0.9), ('zvd', 0.05, 0.9),
    ('zvd', 0.05, 1.1), ('ei', 0.0, 1.3), ('ei', 0.05, 1.0), ('ei', 0.1, 0.8)])
def test_simulated_residual_vibration_matches_the_formula(name, zeta, ratio):
    s = make_shaper(name, F, zeta)
    omega = 2 * np.pi * F * ratio          # the real mode is off the design frequency
    shaped = _residual_amplitude(s.times, s.amplitudes, omega, zeta)
    # V's reference: an unshaped unit step (time-invariance: applied at 0 instead of t_n)
    unshaped = _residual_amplitude(np.array([0.0]), np.array([1.0]), omega, zeta)
    assert unshaped == pytest.approx(1 / np.sqrt(1 - zeta ** 2), rel=1e-9)
    assert shaped / unshaped == pytest.approx(float(s.residual_vibration(F * ratio, zeta)),
                                              abs=1e-8)


# -- apply() and apply_function() ---------------------------------------------------
def _trapezoid(t):
    """Velocity 0 -> 1 -> 0 with breaks at 0, 0.2, 0.8, 1.0 s; 0 outside."""
    return np.interp(t, [0.0, 0.2, 0.8, 1.0], [0.0, 1.0, 1.0, 0.0], left=0.0, right=0.0)


def test_apply_is_exact_for_a_piecewise_linear_command():
    dt = 0.01
    t = np.arange(0, 121) * dt
    s = zvd(3.3, 0.05)                      # t_i are not multiples of dt
    assert np.max(np.abs(s.times / dt - np.round(s.times / dt))) > 0.1
    t_out, u_out = s.apply(t, _trapezoid(t))
    assert np.array_equal(t_out[:t.size], t)
    assert np.allclose(np.diff(t_out), dt, rtol=1e-9, atol=0)
    assert t_out[-1] >= t[-1] + s.duration > t_out[-2]
    assert u_out.shape == t_out.shape
    exact = s.apply_function(_trapezoid)(t_out)
    assert np.max(np.abs(u_out - exact)) < 1e-13
    assert u_out[-1] == 0.0 and u_out.max() == pytest.approx(1.0, abs=1e-12)
    # impulse times rounded to the grid would be visibly wrong: the test can tell
    rounded = sum(a * _trapezoid(t_out - np.round(ti / dt) * dt)
                  for a, ti in zip(s.amplitudes, s.times))
    assert np.max(np.abs(rounded - exact)) > 1e-3


def test_apply_converges_at_second_order_on_a_smooth_command():
    def u(t):
        return np.where((t > 0) & (t < 1), np.sin(np.pi * t) ** 2, 0.0)
    s = ei(2.7, 0.05)
    errors = []
    for dt in (0.01, 0.005):
        t = np.arange(0, int(round(1.2 / dt)) + 1) * dt
        t_out, u_out = s.apply(t, u(t))
        err = np.max(np.abs(u_out - s.apply_function(u)(t_out)))
        assert err <= dt ** 2 / 8 * 2 * np.pi ** 2      # linear interpolation: h^2 max|u''| / 8
        errors.append(err)
    # halving dt cuts the error at least ~4x (more where t_i fall closer to the grid)
    assert errors[0] / errors[1] > 3.0


def test_apply_columns_and_function_shapes():
    dt = 0.02
    t = 0.3 + np.arange(61) * dt            # the grid need not start at 0
    u = np.column_stack([_trapezoid(t - 0.3), -2 * _trapezoid(t - 0.3)])
    s = ei(1.9)
    t_out, u_out = s.apply(t, u)
    assert u_out.shape == (t_out.size, 2)
    _, u0 = s.apply(t, u[:, 0])
    assert np.array_equal(u_out[:, 0], u0) and np.allclose(u_out[:, 1], -2 * u0, atol=1e-15)
    g = s.apply_function(lambda x: np.column_stack([_trapezoid(x - 0.3), np.sin(x)]))
    assert g(t_out).shape == (t_out.size, 2)
    assert np.allclose(g(t_out)[:, 0], u_out[:, 0], atol=1e-13)


def test_apply_rejects_bad_grids():
    s = zv(F)
    with pytest.raises(ParameterError, match='uniform'):
        s.apply(np.array([0.0, 0.1, 0.3]), np.zeros(3))
    with pytest.raises(ParameterError, match='shape'):
        s.apply(np.linspace(0, 1, 11), np.zeros(10))
    with pytest.raises(ParameterError, match='at least 2'):
        s.apply(np.array([0.0]), np.zeros(1))
    # a shaper far longer than the grid is long: 5e7 samples in 4.8 s before the limit
    with pytest.raises(ParameterError, match=r'5e\+07 samples .* more than 1e\+07'):
        zv(1e-6).apply(np.linspace(0.0, 1.0, 101), np.zeros(101))


# -- parameter errors ---------------------------------------------------------------
@pytest.mark.parametrize('ctor', [zv, zvd, ei])
def test_parameter_errors_name_the_parameter_and_its_range(ctor):
    for bad in (0.0, -1.0, 1e-320):      # 1e-320 Hz: infinite impulse times
        with pytest.raises(ParameterError, match=r'f_hz must be a frequency >= 1e-09 Hz'):
            ctor(bad)
    with pytest.raises(ParameterError, match='f_hz must be a number'):
        ctor(True)                           # was taken as 1 Hz
    for bad in (np.nan, np.inf):
        with pytest.raises(ParameterError, match='f_hz must be finite'):
            ctor(bad)
    with pytest.raises(ParameterError, match='f_hz must be a number'):
        ctor('fast')
    for bad in (-0.1, 1.0, 1.5):
        with pytest.raises(ParameterError, match=r'zeta must be a damping ratio in \[0, 1\)'):
            ctor(F, bad)
    with pytest.raises(ParameterError, match='zeta must be finite'):
        ctor(F, np.nan)


def test_v_tol_and_shaper_field_errors():
    for bad in (0.0, 1.0, -0.05, 2.0):
        with pytest.raises(ParameterError, match=r'v_tol must be .* in \(0, 1\)'):
            ei(F, 0.0, bad)
    with pytest.raises(ParameterError, match='v_tol must be finite'):
        ei(F, 0.0, np.nan)
    with pytest.raises(ParameterError, match='sum to 1'):
        Shaper('x', [0.5, 0.6], [0.0, 0.1])
    with pytest.raises(ParameterError, match='start at 0'):
        Shaper('x', [0.5, 0.5], [0.1, 0.2])
    with pytest.raises(ParameterError, match='equal length'):
        Shaper('x', [1.0], [0.0, 0.1])
    with pytest.raises(ParameterError, match='f_hz'):
        zv(F).residual_vibration(-1.0)
    # a ValueError and a NaN before
    with pytest.raises(ParameterError, match='amplitudes and times must be numbers'):
        Shaper('x', 'abc', [0.0])
    for bad in ('a', 1e308):
        with pytest.raises(ParameterError, match=r'f_hz must be frequencies in \[0, 1e300\]'):
            zv(F).residual_vibration(bad)
    s = zv(F)
    with pytest.raises(ValueError):          # read-only arrays: the shaper is frozen
        s.amplitudes[0] = 0.0
