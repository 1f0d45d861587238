"""Desired outputs: Waypoints, SampledTrajectory, from_description, u_rigid on them.

References are independent of the code under test: finite differences of z_d, the
RestToRest polynomial each move must equal, and samples of a RestToRest.
"""
import json

import numpy as np
import pytest

from stableinv_ros.errors import ParameterError
from stableinv_ros.models.rigid_beam import RigidBeamInverse
from stableinv_ros.trajectories import (RestToRest, SampledTrajectory, Waypoints,
                                        from_description)

# 0 -> 30 -> -10 -> 5 deg in 1, 0.5, 0.8 s; 0.2 s dwell at 30 deg, none at -10 deg
WP = Waypoints.from_degrees([0.0, 30.0, -10.0, 5.0], [1.0, 0.5, 0.8], [0.2, 0.0], t0=0.1)
R2R = RestToRest.from_degrees(0.0, 30.0, 1.0)


def _breakpoints(w):
    """Start and end of every move [s]."""
    return np.concatenate([w.starts, w.starts + w.segment_durations])


# -- Waypoints ------------------------------------------------------------------------
def test_waypoints_timing_and_interface():
    assert np.allclose(WP.starts, [0.1, 1.3, 1.8])           # 0.1 + 1 + 0.2, + 0.5 + 0
    assert WP.t0 == 0.1 and np.isclose(WP.tf, 2.6) and np.isclose(WP.duration, 2.5)
    assert WP.m == 1 and WP.z0.shape == WP.zf.shape == (1,)
    assert np.allclose(np.degrees([WP.z0[0], WP.zf[0]]), [0.0, 5.0])
    for k in range(5):
        assert WP(np.linspace(0, 3, 7), k).shape == (7, 1)
    # the fastest move is 30 -> -10 deg in 0.5 s: 35/16 * 40 deg / 0.5 s
    assert np.allclose(WP.peak_velocity(), np.radians(35 / 16 * 40 / 0.5))
    t = np.linspace(0.0, 3.0, 30001)
    assert np.isclose(np.abs(WP(t, 1)).max(), WP.peak_velocity()[0], rtol=1e-6)


def test_each_move_is_the_rest_to_rest_polynomial():
    p = np.degrees(WP.points)
    for i, (s, T) in enumerate(zip(WP.starts, WP.segment_durations)):
        ref = RestToRest.from_degrees(p[i], p[i + 1], T, t0=s)
        t = np.linspace(s, s + T, 201)
        for k in range(5):
            assert np.allclose(WP(t[1:-1], k), ref(t[1:-1], k), rtol=1e-12, atol=1e-12)


def test_waypoint_derivatives_match_finite_differences():
    # central differences of the next lower derivative, away from the move ends
    # where the 4th derivative jumps; chained, orders 1..4 rest on z_d itself
    t = np.linspace(-0.2, 3.0, 3201)
    t = t[np.abs(t[:, None] - _breakpoints(WP)).min(axis=1) > 1e-3]
    h = 1e-4
    for k in range(1, 5):
        fd = (WP(t + h, k - 1) - WP(t - h, k - 1)) / (2 * h)
        exact = WP(t, k)
        assert np.abs(fd - exact).max() < 3e-6 * np.abs(exact).max()   # measured <= 1.3e-6


def test_waypoints_values_and_continuity_at_every_breakpoint():
    ends = WP.starts + WP.segment_durations
    assert np.allclose(WP(ends)[:, 0], WP.points[1:], rtol=0, atol=1e-15)
    assert np.allclose(WP(WP.starts)[:, 0], WP.points[:-1], rtol=0, atol=1e-15)
    bp, d = _breakpoints(WP), 1e-9
    t = np.linspace(-0.2, 3.0, 32001)
    for k in range(4):
        jump = np.abs(WP(bp + d, k) - WP(bp - d, k)).max()
        if k < 3:       # derivatives 0..2: continuous to rounding
            assert jump < 1e-12 * max(1.0, np.abs(WP(t, k)).max())
        else:           # jerk: continuous, it changes by at most 2 d max|z''''|
            assert jump < 2.2 * d * np.abs(WP(t, 4)).max()
    for k in (1, 2, 3):  # at rest at every waypoint, and before t0 / after tf
        assert np.allclose(WP(bp, k), 0.0, atol=1e-12)
    assert np.all(np.isfinite(WP(t, 4)))


def test_a_dwell_holds_the_waypoint():
    t = np.linspace(1.1, 1.3, 101)                 # the 0.2 s dwell at 30 deg
    assert np.allclose(np.degrees(WP(t)[:, 0]), 30.0, rtol=0, atol=1e-12)
    for k in range(1, 5):
        assert np.all(WP(t, k) == 0.0)
    # constant before t0 and after tf, with zero derivatives
    out = np.array([-5.0, 0.0, 0.1, 2.6, 2.7, 50.0])
    assert np.allclose(np.degrees(WP(out)[:, 0]), [0, 0, 0, 5, 5, 5], atol=1e-12)
    for k in range(1, 5):
        assert np.all(WP(out, k) == 0.0)


def test_two_waypoints_are_the_rest_to_rest_polynomial():
    w = Waypoints.from_degrees([0.0, 30.0], [1.0])
    t = np.linspace(-0.5, 1.5, 401)
    for k in range(5):
        assert np.allclose(w(t, k), R2R(t, k), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('args, words', [
    (([10.0], []), ['waypoints_deg', 'at least 2']),
    (([0.0, 200.0], [1.0]), ['waypoints_deg[1]', '200', '[-180, 180] deg']),
    (([0.0, float('nan')], [1.0]), ['waypoints_deg[1]', 'finite']),
    (([[0.0, 1.0]], [1.0]), ['waypoints_deg', '1-D']),
    (([0.0, 10.0, 20.0], [1.0]), ['segment_durations', 'needs 2', 'got 1']),
    (([0.0, 10.0, 20.0], [1.0, 0.0]), ['segment_durations[1]', '> 0 s']),
    (([0.0, 10.0, 20.0], [1.0, -1.0]), ['segment_durations[1]', '> 0 s']),
    (([0.0, 10.0, 20.0], [1.0, float('inf')]), ['segment_durations[1]', 'finite']),
    (([0.0, 10.0, 20.0], [1.0, 1.0], [0.1, 0.1]), ['dwell_times', 'needs 1', 'got 2']),
    (([0.0, 10.0, 20.0], [1.0, 1.0], [-0.1]), ['dwell_times[0]', '>= 0 s']),
    (([0.0, 10.0, 20.0], [1.0, 1.0], [float('nan')]), ['dwell_times[0]', 'finite']),
])
def test_waypoint_errors_name_the_parameter(args, words):
    with pytest.raises(ParameterError) as e:
        Waypoints.from_degrees(*args)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize('args, words', [
    ((0.0, 200.0, 1.0), ['z_end_deg[0]', '200', '[-180, 180] deg']),
    ((-1e9, 30.0, 1.0), ['z_start_deg[0]', '[-180, 180] deg']),
    ((0.0, float('nan'), 1.0), ['z_end_deg[0]', 'finite']),
    ((0.0, 'a', 1.0), ['z_end_deg', 'number', "'a'"]),
    ((0.0, 30.0, 'x'), ['duration', 'number [s]']),
    ((0.0, 30.0, [1.0, 2.0]), ['duration', 'number [s]']),
    ((0.0, 30.0, float('inf')), ['duration', 'finite']),
    ((0.0, 30.0, 0.0), ['duration', '> 0 s']),
    ((0.0, 30.0, 1.0, None), ['t0', 'number [s]']),
])
def test_rest_to_rest_errors_name_the_parameter(args, words):
    """As Waypoints.from_degrees: before, 1e9 deg was accepted (the output is an angle in
    (-180, 180]) and a string ended in numpy's TypeError."""
    with pytest.raises(ParameterError) as e:
        RestToRest.from_degrees(*args)
    for w in words:
        assert w in str(e.value)


def test_rest_to_rest_si_constructor_call_and_description_name_the_parameter():
    """The SI constructor, the order of a derivative and a description get the same
    checks (before: 10 rad was solved, order=-1 returned z, a string t0 or kind=[]
    ended in numpy's / Python's TypeError)."""
    for args, text in (((0.0, 10.0), r'z_end\[0\] = 10 rad is outside the allowed range'),
                       (('a', 0.5), r"z_start must be real numbers \[rad\], got 'a'"),
                       ((0.0, 0.5, 'a', 1.0), 't0 must be a number'),
                       ((0.0, 0.5, 0.0, None), 'tf must be a number')):
        with pytest.raises(ParameterError, match=text):
            RestToRest(*args)
    z = RestToRest(0.0, 0.5)
    for order in (-1, 1.5):
        with pytest.raises(ParameterError, match='order must be an integer >= 0'):
            z([0.5], order=order)
    d = z.describe()
    for key, value, text in (('z_end_deg', 1000.0, r'z_end_deg\[0\] = 1000 deg'),
                             ('z_start_deg', 'a',
                              r"z_start_deg must be real numbers \[deg\], got 'a'"),
                             ('t0', None, 't0 must be a number'),
                             ('kind', [], 'unknown trajectory kind')):
        with pytest.raises(ParameterError, match=text):
            from_description({**d, key: value})
    assert from_description(d)([0.25])[0, 0] == pytest.approx(z([0.25])[0, 0], abs=1e-15)


def test_waypoint_si_constructor_checks_the_range_in_rad():
    with pytest.raises(ParameterError, match=r'points\[0\].*\[-3.14159, 3.14159\] rad'):
        Waypoints([4.0, 0.0], [1.0])
    with pytest.raises(ParameterError, match='t0'):
        Waypoints([0.0, 1.0], [1.0], t0=float('nan'))
    with pytest.raises(ParameterError, match=r't0 must be a number \[s\]'):
        Waypoints([0.0, 1.0], [1.0], t0='a')         # numpy's TypeError before
    assert np.isclose(Waypoints.from_degrees([-180.0, 180.0], [2.0]).zf[0], np.pi)


# -- SampledTrajectory ----------------------------------------------------------------
def test_samples_of_the_polynomial_on_t0_tf_are_reproduced_exactly():
    # the degree-7 polynomial lies in the spline space and meets its end conditions,
    # so the interpolating spline is that polynomial, to rounding
    ts = np.linspace(0.0, 1.0, 101)
    s = SampledTrajectory(ts, R2R(ts)[:, 0])
    t = np.linspace(-0.3, 1.3, 4001)
    for k, tol in zip(range(4), (1e-13, 5e-12, 5e-10, 2e-8)):   # measured 1e-14 .. 2e-9
        assert np.abs(s(t, k) - R2R(t, k)).max() < tol * np.abs(R2R(t, k)).max()
    assert np.allclose(s.peak_velocity(), R2R.peak_velocity(), rtol=1e-12)


def test_samples_at_100_hz_with_rest_around_the_move_reproduce_it():
    # rest before t0 and after tf: the 4th-derivative jumps at t0, tf are not in the
    # (C^6 at the samples) spline space, so this is a true approximation test
    ts = np.linspace(-0.2, 1.2, 141)                      # 100 Hz
    s = SampledTrajectory(ts, R2R(ts)[:, 0])
    t = np.linspace(-0.5, 1.5, 20001)
    err = [np.abs(s(t, k) - R2R(t, k)).max() for k in range(5)]
    peak = [np.abs(R2R(t, k)).max() for k in range(5)]
    assert err[0] < 3e-8                                  # rad; measured 6.9e-9
    assert err[1] < 1e-5 * peak[1]                        # measured 2.3e-6
    assert err[2] < 6e-4 * peak[2]                        # measured 2.0e-4
    assert err[3] < 6e-2 * peak[3]                        # measured 2.0e-2 (next to t0, tf)
    assert np.abs(s(t, 4)).max() < 2.0 * peak[4]          # bounded; error 0.5 of the peak
    assert np.isclose(s.peak_velocity()[0], R2R.peak_velocity()[0], rtol=1e-5)


def test_sampled_trajectory_is_at_rest_to_third_order_at_its_ends():
    ts = np.linspace(0.0, 2.7, 271)                        # WP at 100 Hz
    s = SampledTrajectory.from_degrees(ts, np.degrees(WP(ts)[:, 0]))
    assert s.t0 == 0.0 and s.tf == 2.7 and s.m == 1 and np.isclose(s.duration, 2.7)
    for k in (1, 2, 3):
        ends = s.spline(np.array([s.t0, s.tf]), nu=k)
        assert np.abs(ends).max() < 1e-9 * np.abs(s(ts, k)).max()
        d = 1e-6              # just inside: derivative k is O(d^(4-k)), continuous
        assert np.abs(s(np.array([s.t0 + d, s.tf - d]), k)).max() < 1e-3 * np.abs(s(ts, k)).max()
    out = np.array([-1.0, 0.0, 2.7, 3.0])
    assert np.array_equal(s(out)[:, 0], s.z[[0, 0, -1, -1]])
    for k in range(1, 5):
        assert np.all(s(out, k) == 0.0)


def test_coarse_samples_of_the_polynomial_pass_until_12_intervals():
    for n in (20, 12):      # rest ratio 16/n^3: 2.0e-3, 9.3e-3 (REST_TOLERANCE 1e-2)
        ts = np.linspace(0.0, 1.0, n + 1)
        SampledTrajectory(ts, R2R(ts)[:, 0])
    ts = np.linspace(0.0, 1.0, 11)                         # 1.6e-2: refused
    with pytest.raises(ParameterError, match='not at rest at t = 0 s'):
        SampledTrajectory(ts, R2R(ts)[:, 0])


T20 = np.linspace(0.0, 1.0, 21)
Z20 = R2R(T20)[:, 0]


def _with(array, k, value):
    a = array.copy()
    a[k] = value
    return a


@pytest.mark.parametrize('t, z, words', [
    (T20[:7], Z20[:7], ['at least 8 samples', 'got 7']),
    (T20, Z20[:-1], ['same length']),
    (_with(T20, 3, np.nan), Z20, ['t[3]', 'sample 3', 'finite']),
    (_with(T20, 5, T20[4]), Z20, ['strictly increasing', 'sample 5', 't = 0.2 s']),
    (T20, _with(Z20, 6, np.inf), ['sample 6', 't = 0.3 s', 'finite']),
    (T20, _with(Z20, 10, np.radians(190.0)), ['sample 10', 't = 0.5 s', '190 deg',
                                              '[-180, 180] deg']),
    (T20[:15], Z20[:15], ['not at rest at t = 0.7 s', 'last interval']),
    (T20, Z20 + 0.1 * T20, ['not at rest at t = 0 s', 'first interval']),
    # strings were a ValueError, a complex z lost its imaginary part with a warning only
    (T20, Z20.astype(str), ['z must be real numbers [rad]']),
    (T20, Z20 + 1j, ['z must be real numbers [rad]', 'complex']),
    (T20.astype(object), Z20, ['t must be real numbers [s]']),
])
def test_sample_errors_name_the_sample(t, z, words):
    with pytest.raises(ParameterError) as e:
        SampledTrajectory(t, z)
    for w in words:
        assert w in str(e.value)


def test_a_step_is_too_rough_and_the_worst_interval_is_named():
    t = np.linspace(0.0, 1.0, 101)
    worst = r'on \[0\.[45]\d, 0\.5\d?\] s \(samples (4[7-9]|5[0-2]), \d+\)'   # by the step
    with pytest.raises(ParameterError, match=f'too rough.*{worst}.*cubic spline.*% of the range'):
        SampledTrajectory(t, np.where(t < 0.495, 0.0, 0.5))
    # a ramp over 5 samples: the splines agree to 0.4 %, the degree-7 one overshoots 1.9 %
    with pytest.raises(ParameterError, match='overshoots the sample range'):
        SampledTrajectory(t, 0.5 * np.clip((t - 0.3) / 0.05, 0.0, 1.0))
    SampledTrajectory(t, np.zeros_like(t))                 # constant: nothing to ring


def test_from_file_round_trips(tmp_path):
    ts = np.linspace(0.0, 1.0, 101)
    ref = SampledTrajectory(ts, R2R(ts)[:, 0])
    t = np.linspace(-0.1, 1.1, 241)
    np.savez(tmp_path / 'rad.npz', t=ts, z=ref.z)
    np.savez(tmp_path / 'deg.npz', t=ts, z_deg=np.degrees(ref.z))
    np.savetxt(tmp_path / 'deg.csv', np.column_stack([ts, np.degrees(ref.z), ts * 0]),
               delimiter=',', header='t, z_deg, note', comments='', fmt='%.17g')
    (tmp_path / 'rad.CSV').write_text('z,t\n\n' + ''.join(
        f'{float(zk)!r},{float(tk)!r}\n' for tk, zk in zip(ts, ref.z)))
    for name in ('rad.npz', 'deg.npz', 'deg.csv', 'rad.CSV'):
        s = SampledTrajectory.from_file(tmp_path / name)
        assert np.array_equal(s.t, ts)
        assert np.abs(s.z - ref.z).max() < 1e-15, name      # deg -> rad: rounding only
        assert _same(s, ref, t), name


def test_from_file_errors(tmp_path):
    def refused(name, content, *words):
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
        with pytest.raises(ParameterError) as e:
            SampledTrajectory.from_file(path)
        for w in words:
            assert w in str(e.value)
    refused('gone.npz', None, 'gone.npz', 'does not exist')
    refused('z.txt', 't,z\n', '.npz or .csv', "'.txt'")
    refused('bad.npz', b'not a zip file', 'cannot read', 'as .npz')
    refused('bad.csv', b'\xff\xfe\x00t', 'cannot read')
    refused('empty.csv', '\n\n', 'is empty')
    refused('cols.csv', 'time,z_deg\n0,0\n', 'must hold t [s]', 'one of z_deg [deg] or z [rad]',
            "it holds ['time', 'z_deg']")
    refused('both.csv', 't,z,z_deg\n0,0,0\n', 'one of z_deg')
    refused('word.csv', 't,z\n0,0\n0.1,abc\n', 'line 3', "column 'z'", "'abc'")
    refused('short.csv', 't,z\n0,0\n0.1\n', 'line 3', "column 'z'")
    np.savez(tmp_path / 'cols.npz', time=T20, z=Z20)
    refused('cols.npz', None, 'cols.npz', 'must hold t')
    np.savez(tmp_path / 'text.npz', t=T20.astype(str), z=np.array(['a'] * 21))
    refused('text.npz', None, 'text.npz', 't must be real numbers [s]')
    refused('few.csv', 't,z\n0,0\n1,0\n', 'few.csv', 'at least 8 samples')


def test_more_samples_than_the_cap_are_refused_before_they_are_parsed(tmp_path, monkeypatch):
    import stableinv_ros.trajectories as tr
    monkeypatch.setattr(tr, 'MAX_SAMPLES', 50)
    t = np.linspace(0.0, 1.0, 51)
    lines = 't,z\n' + ''.join(f'{a},{"x" if k == 50 else 0}\n' for k, a in enumerate(t))
    (tmp_path / 'many.csv').write_text(lines)        # its last line would not even parse
    np.savez(tmp_path / 'many.npz', t=t, z=np.zeros(51))
    for f in ('many.csv', 'many.npz'):
        with pytest.raises(ParameterError, match=f"'.*{f}'.*at most 5e\\+01 samples, got 51"):
            SampledTrajectory.from_file(tmp_path / f)
    with pytest.raises(ParameterError, match='at most 5e\\+01 samples, got 51'):
        SampledTrajectory(t, np.zeros(51))
    SampledTrajectory(t[:50] * 50 / 49, np.zeros(50))       # at the cap: taken


# -- descriptions ---------------------------------------------------------------------
def _same(a, b, t):
    """a and b agree in derivatives 0..4 to a relative 1e-13 * 30^k of their peaks: the
    1-ulp rounding of rad -> deg -> rad grows by about 1/h per derivative of a spline
    through samples h = 0.01 s apart (measured 2e-16, 1e-14, 8e-13, 3e-11, 6e-10)."""
    return all(np.abs(a(t, k) - b(t, k)).max() <= 1e-13 * 30.0 ** k * np.abs(a(t, k)).max()
               for k in range(5))


def test_from_description_round_trips_every_kind():
    ts = np.linspace(-0.2, 1.2, 141)
    kinds = [R2R, RestToRest.from_degrees([0.0, 10.0], [30.0, -5.0], 0.5, t0=0.2), WP,
             SampledTrajectory(ts, R2R(ts)[:, 0])]
    t = np.linspace(-0.5, 3.0, 701)
    for tr in kinds:
        d = json.loads(json.dumps(tr.describe()))           # as a results file holds it
        assert {'kind', 'z_start_deg', 'z_end_deg', 't0', 'tf'} <= d.keys()
        back = from_description(d)
        assert type(back) is type(tr) and back.t0 == tr.t0 and np.isclose(back.tf, tr.tf)
        assert _same(back, tr, t), d['kind']
    assert [tr.describe()['kind'] for tr in kinds] == ['rest_to_rest_poly7'] * 2 + [
        'waypoints', 'samples']
    old = {'z_start_deg': [0.0], 'z_end_deg': [30.0], 't0': 0.0, 'tf': 1.0}  # no 'kind'
    assert _same(from_description(old), R2R, t)


def test_from_description_errors():
    with pytest.raises(ParameterError, match="unknown trajectory kind 'spline'"):
        from_description({'kind': 'spline'})
    with pytest.raises(ParameterError, match="unknown trajectory kind None"):
        from_description({'z_start_deg': [0.0]})
    with pytest.raises(ParameterError, match="'waypoints' .* lacks 'segment_durations'"):
        from_description({'kind': 'waypoints', 'waypoints_deg': [0, 1], 't0': 0.0})
    with pytest.raises(ParameterError, match='must be a dict'):
        from_description([1, 2])


def test_order_must_be_a_non_negative_integer():
    for bad in (-1, 1.5, True):
        with pytest.raises(ParameterError, match='order'):
            WP(0.5, bad)


# -- u_rigid --------------------------------------------------------------------------
def test_rigid_inverse_of_waypoints_is_the_velocity():
    inv = RigidBeamInverse(WP)
    t = np.linspace(-0.5, 3.0, 1001)
    assert np.array_equal(inv(t), WP(t, 1))
    tu, u = inv.samples(step=1e-3)
    assert tu[0] == WP.t0 and np.isclose(tu[-1], WP.tf) and tu.size % 2 == 1
    h = 1e-5                                # independent: central differences of z_d
    assert np.abs(u - (WP(tu + h) - WP(tu - h)) / (2 * h)).max() < 1e-7 * np.abs(u).max()
    ts = np.linspace(0.0, 1.0, 101)
    s = SampledTrajectory(ts, R2R(ts)[:, 0])
    assert np.allclose(RigidBeamInverse(s)(ts), R2R(ts, 1), atol=1e-11)
    assert np.array_equal(RigidBeamInverse(R2R)(t), R2R(t, 1))
    with pytest.raises(ParameterError, match='RestToRest, Waypoints, SampledTrajectory'):
        RigidBeamInverse(lambda t, order=0: t)
