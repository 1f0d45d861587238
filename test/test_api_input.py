"""Bad input to the Python API: a ParameterError (or the solver's own error) naming the
parameter, never a bare numpy/pathlib traceback, a silent NaN or a hang.

Each case is one finding of a report-only sweep of the API (1,719 calls, 2026-12-17);
the comment says what it did before. The CLI's and the nodes' sweeps are in
test_cli_input.py and test_ros_nodes.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from stableinv_ros import robustness, shaping
from stableinv_ros.errors import ParameterError, SingularInverseError
from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.models.ancf.modes import first_of_kind
from stableinv_ros.models.factory import gravity_direction, make_model, params_of
from stableinv_ros.models.two_arm import TwoArm
from stableinv_ros.results import Result
from stableinv_ros.simulation import InputSignal, Simulator, alpha_parameters, simulate
from stableinv_ros.simulation import spectral_radius
from stableinv_ros.trajectories import RestToRest, SampledTrajectory, Waypoints

ZD = RestToRest.from_degrees(0, 30, 1)
T = np.linspace(0, 1, 101)
U = 0.01 * np.sin(np.pi * T)[:, None]
G = dict(t=np.arange(5.), u=np.zeros((5, 1)), q=np.zeros((5, 2)), v=np.zeros((5, 2)),
         z=np.zeros((5, 1)), z_d=np.zeros((5, 1)))


def _samples(scale):
    z = np.degrees(RestToRest.from_degrees(0, 20, 2)(np.linspace(0, 2, 201))[:, 0])
    return SampledTrajectory.from_degrees(np.arange(201) * scale, z)


CASES = {
    # -- trajectories
    'z_d(t) of a string (ValueError)': (lambda: ZD('abc'), r'^t must be real numbers'),
    'z_d(NaN) (returned NaN)': (lambda: ZD(float('nan')), r'^t\[0\] must be finite'),
    'z_d(2-D t) (flattened)': (lambda: ZD(np.zeros((2, 2))), r'^t must be a time or a 1-D'),
    'a 1e-300 s move (NaN derivatives)': (lambda: RestToRest.from_degrees(0, 30, 1e-300),
                                          r'the duration is 1e-300 s, shorter than 1e-06'),
    't0 = 1e300 (duration 0, a grid ValueError)': (
        lambda: Waypoints.from_degrees([0, 10, 20], [1, 1], t0=1e300), r'^t0 = 1e\+300 s'),
    'segments of 1e308 s (tf = inf, OverflowError)': (
        lambda: Waypoints.from_degrees([0, 10, 20], [1e308, 1e308]), r'^tf = inf s'),
    't0 = 1e15 (knots not increasing)': (lambda: RestToRest.from_degrees(0, 30, 1, t0=1e15),
                                         r'^t0 = 1e\+15 s is outside'),
    'samples 1e-300 s apart (numpy ValueError)': (
        lambda: _samples(1e-300), r'closest spacing of the samples is 1e-300 s'),
    'samples 1e300 s apart (LinAlgError)': (lambda: _samples(1e300), r'^tf = 2e\+302 s'),
    'a bool angle (taken as 1 deg)': (lambda: RestToRest.from_degrees(True, 30, 1),
                                      r'^z_start_deg must be real numbers'),
    'no outputs (refused only by solve)': (lambda: RestToRest([], []),
                                           r'need at least one output value'),
    'a trajectory file of None (pathlib TypeError)': (
        lambda: SampledTrajectory.from_file(None), r'must be a path'),
    # -- Problem / solve
    'meta naming a solver key (overwrote it)': (
        lambda: solve(Problem(TwoArm(), ZD, meta={'pre': 'mine'})), r"^meta key 'pre'"),
    'meta not JSON (TypeError at save_npz)': (
        lambda: solve(Problem(TwoArm(), ZD, meta={'x': {1, 2}})), r'JSON-serialisable'),
    'a bool initial guess (taken as numbers)': (
        lambda: solve(Problem(TwoArm(), ZD, initial_guess=np.zeros(2891, bool))),
        r'initial_guess must be an array of 2891 real numbers'),
    'a complex initial guess (imaginary part dropped)': (
        lambda: solve(Problem(TwoArm(), ZD, initial_guess=np.zeros(2891) + 1j)),
        r'initial_guess must be an array of 2891 real numbers'),
    "select_start with bc='original' (ignored)": (
        lambda: solve(Problem(TwoArm(), ZD, select_start=[0], bc='original')),
        r'select_start and select_end choose'),
    "estimate_condition='no' (taken as True)": (
        lambda: solve(Problem(TwoArm(), ZD, estimate_condition='no')),
        r'^estimate_condition must be True or False'),
    "level='' (the model's default)": (lambda: solve(Problem(TwoArm(), ZD, level='')),
                                       r'^level must be None'),
    'progress of no arguments (TypeError in the work)': (
        lambda: solve(Problem(TwoArm(), ZD, progress=lambda: None)),
        r'^progress must take two arguments'),
    # -- models
    "TwoArm(L1='abc') (float() ValueError)": (lambda: TwoArm(L1='abc'),
                                              r'^L1 must be a number > 0 and <= 100 m'),
    'TwoArm(L1=1e300) (OverflowError)': (lambda: TwoArm(L1=1e300), r'^L1 must be a number'),
    'TwoArm(k=True) (taken as 1)': (lambda: TwoArm(k=True), r'^k must be a number'),
    'ANCF length 1e300 (inf/NaN mass matrix)': (
        lambda: AncfManipulator(elements=2, length=1e300), r'^length must be a number'),
    'ANCF E = 1e300 (accepted)': (lambda: AncfManipulator(elements=2, E=1e300),
                                  r'^E must be a number > 0 and <= 1e\+13 Pa'),
    "gravity_direction 'ab' (bare ValueError)": (
        lambda: AncfManipulator(elements=2, gravity=9.81, gravity_direction='ab'),
        r'^gravity_direction must be a non-zero finite 2-vector'),
    'make_model(None) (AttributeError)': (lambda: make_model(None),
                                          r'^the parameter values must be a dict'),
    'params_of(None) (AttributeError)': (lambda: params_of(None), r'^model must be a model'),
    'replace() with a params.py name (TypeError)': (
        lambda: AncfManipulator(elements=2).replace(youngs_modulus=2e7),
        r"'youngs_modulus' is no parameter of AncfManipulator; it takes elements"),
    'a NaN output at rest (returned NaN)': (lambda: TwoArm().equilibrium(np.array([np.nan])),
                                            r'^the output z must be 1 finite'),
    'gravity_direction(NaN) (returned NaN)': (lambda: gravity_direction(float('nan')),
                                              r'^gravity_angle_deg must be finite'),
    # -- results
    'a NaN u written (load_npz refused its own file)': (
        lambda: Result(**{**G, 'u': np.full((5, 1), np.nan)}).save_npz('/tmp/never.npz'),
        r'^Result.u holds non-finite values'),
    'a complex u (imaginary part dropped)': (lambda: Result(**{**G, 'u': G['u'] + 1j}),
                                             r'^Result.u must be an array of real numbers'),
    'an object extra (written pickled, unreadable)': (
        lambda: Result(**G, extras={'x': {'a': 1}}).save_npz('/tmp/never.npz'),
        r"^extra 'x' must be an array of numbers or strings"),
    'save_npz(None) (pathlib TypeError)': (lambda: Result(**G).save_npz(None),
                                           r'^the result file must be a file path'),
    'a decreasing t (accepted)': (lambda: Result(**{**G, 't': G['t'][::-1]}),
                                  r'^Result.t must not decrease'),
    # -- simulation
    "t_end 'abc' (float() ValueError)": (lambda: simulate(TwoArm(), T, U, 'abc'),
                                         r'^t_end must be a number'),
    't_end True (1 s)': (lambda: simulate(TwoArm(), T, U, True), r'^t_end must be a number'),
    'simulate(None) (AttributeError)': (lambda: simulate(None, T, U, 1.5),
                                        r'^model must be a MultibodyModel'),
    'tol 1e300 (OverflowError in the model)': (
        lambda: simulate(TwoArm(), T, U, 1.5, tol=1e300), r'^tol must be > 0 and <= 0.0001'),
    'points_per_element 1e7 (45 GiB after the run)': (
        lambda: simulate(AncfManipulator(elements=2), T, 30 * U, 1.5,
                         points_per_element=10 ** 7),
        r'^points_per_element must be an integer >= 1 and <= 1000'),
    'complex input samples (imaginary part dropped)': (
        lambda: simulate(TwoArm(), T + 1j, U + 1j, 1.5), r'^input samples must be real'),
    'z_d samples of another length (reshape ValueError)': (
        lambda: simulate(TwoArm(), T, U, 1.5, z_d=(T, np.zeros(50))), r'^z_d samples must'),
    'z_d samples decreasing (garbage z_d)': (
        lambda: simulate(TwoArm(), T, U, 1.5, z_d=(T[::-1], T)),
        r'^z_d sample times must be strictly increasing'),
    'progress=5 (TypeError in the run)': (lambda: simulate(TwoArm(), T, U, 1.5, progress=5),
                                          r'^progress must be a callable'),
    'run(t, None) (TypeError)': (lambda: Simulator(TwoArm()).reset([0.0, 0.0]).run(0.01, None),
                                 r'^drive must be a callable'),
    "restore('x') (unpack ValueError)": (
        lambda: Simulator(TwoArm()).reset([0.0, 0.0]).restore('x'), r'^restore takes a state'),
    "at_rest('x') (UFuncTypeError)": (lambda: Simulator(TwoArm()).reset([0.0, 0.0]).at_rest('x'),
                                      r'^v_tol must be a number'),
    'a drive of the wrong size (matmul ValueError)': (
        lambda: Simulator(TwoArm()).reset([0.0, 0.0]).run(0.01, lambda s: np.zeros(3)),
        r'^drive\(t\) must return 1 finite number'),
    'input samples 1e308 s apart (an inf integral)': (
        lambda: InputSignal([-1e308, 0, 1e308], [1, 1, 1], 'linear'),
        r'^input sample times must be within'),
    'u(NaN) (returned 0)': (lambda: InputSignal(T, U)(np.nan), r'^t must be finite'),
    'derivative(dt=0) (NaN)': (lambda: InputSignal(T, U).derivative(0.5, dt=0),
                               r'^dt must be > 0 s'),
    'alpha_parameters(NaN) (NaNs)': (lambda: alpha_parameters(float('nan')),
                                     r'^rho_inf must be finite'),
    'alpha_parameters(1.5) (accepted)': (lambda: alpha_parameters(1.5),
                                         r'^rho_inf must be in \[0, 1\]'),
    'spectral_radius at inf (LinAlgError)': (lambda: spectral_radius(0.9, float('inf')),
                                             r'^omega_h must be finite'),
    # -- shaping and robustness
    'a shaper of 1e308 s (OverflowError)': (
        lambda: shaping.Shaper('x', [0.5, 0.5], [0.0, 1e308]).apply(T, np.ones(101)),
        r'the shaped input would have inf samples'),
    'a complex command (imaginary part dropped)': (
        lambda: shaping.zv(1.0).apply(T, np.ones(101) + 1j), r'^u must be real numbers'),
    'apply_function(None) (TypeError at the call)': (
        lambda: shaping.zv(1.0).apply_function(None), r'^f must be a callable'),
    "a shaped function at 'a' (float() ValueError)": (
        lambda: shaping.zv(1.0).apply_function(np.sin)('a'), r'^t must be real numbers'),
    'stable_inversion of values None (TypeError)': (
        lambda: robustness.stable_inversion(None, 2, ZD), r'^values must be a dict'),
    'a 1e-6 Hz ZV shaper (5e8 samples: it hung)': (
        lambda: robustness.shaped(ZD, 0.0, shaping.zv(1e-6)),
        r'the shaped command would have 5e\+08 samples'),
    'methods=None (TypeError)': (lambda: robustness.robustness_study(methods=None),
                                 r'^methods must be a list'),
    "ratios=['1.0'] (isfinite TypeError)": (
        lambda: robustness.robustness_study(ratios=['1.0']),
        r"^ratios must be real numbers, got \['1.0'\]"),
    'ratios=[True] (ratio 1)': (lambda: robustness.robustness_study(ratios=[True]),
                                r'^ratios must be real numbers, got \[True\] \(bool\)'),
    "keep_traces='abc' (TypeError after the design)": (
        lambda: robustness.robustness_study(keep_traces='abc'), r'^keep_traces must be a list'),
    "the two-link arm's parameters (ignored)": (
        lambda: robustness.robustness_study({'link1_length': 0.3}),
        r"'link1_length' is a parameter of the two-link arm"),
    'rigid from -1e9 s (7 TiB MemoryError)': (lambda: robustness.rigid(ZD, -1e9),
                                              r'1e\+12 samples, more than 1e\+07'),
    'stable_inversion of z_d None (AttributeError after a solve)': (
        lambda: robustness.stable_inversion({}, 2, None), r'^z_d must be a trajectory'),
    'first_of_kind(None) (AttributeError)': (lambda: first_of_kind(None, 'bending'),
                                             r'^modes must be the Modes'),
}


@pytest.mark.parametrize('case', list(CASES))
def test_bad_api_input_is_a_parameter_error(case):
    call, match = CASES[case]
    with pytest.raises(ParameterError, match=match):
        call()


def test_a_numerically_singular_arm_is_a_singular_inverse_error():
    """A link of 1e-300 m is within (0, 100] m, but its mass matrix is 0: numpy's
    LinAlgError from inside the solve becomes the solver's SingularInverseError."""
    with pytest.raises(SingularInverseError, match='numerically singular'):
        solve(Problem(TwoArm(L1=1e-300), ZD))


def test_numeric_strings_are_taken_as_their_values():
    """pre='0.5' passed the range check and then failed on the string (TypeError); the
    checked value is the one used now."""
    res = solve(Problem(TwoArm(), ZD, pre='0.5', tol='1e-8', max_iter='30'))
    assert res.meta['pre'] == 0.5 and res.meta['newton']['xtol'] == pytest.approx(1e-7)


def test_orders_beyond_the_polynomial_are_zero_at_once():
    """order = 1e8 ran the polynomial derivative loop for minutes; the pieces are of
    degree 7, so every order above 7 is zero (and 7 itself is not)."""
    wp = Waypoints.from_degrees([0, 20], [1])
    for zd in (ZD, wp):
        assert np.array_equal(zd(np.linspace(0, 1, 5), order=10 ** 8), np.zeros((5, 1)))
        assert np.abs(zd(np.linspace(0.1, 0.9, 5), order=7)).max() > 0


def test_gravity_along_a_huge_vector_keeps_its_direction():
    """(1e200, 1e200): its norm overflowed, and gravity was silently switched off."""
    d = TwoArm(gravity=9.81, gravity_direction=(1e200, 1e200)).gravity_direction
    np.testing.assert_allclose(d, [2 ** -0.5, 2 ** -0.5], rtol=1e-15)


def test_keep_traces_none_means_no_traces():
    study = robustness.robustness_study(ratios=[1.0], payload_changes=[], plant_elements=2,
                                        t_after=0.1, methods=['rigid'], keep_traces=None)
    assert len(study.rows) == 1 and study.traces == {}


def test_solver_meta_lists_every_key_the_solver_writes():
    """solve.SOLVER_META (the keys a Problem's meta may not take) is every key a solve
    writes itself: checked on a real result, so the list cannot fall behind _attempt;
    the caller's own keys (numpy scalars too, as save_npz converts them) are kept."""
    from stableinv_ros.inversion.solve import SOLVER_META
    res = solve(Problem(TwoArm(), ZD, meta={'mine': np.int64(3)}))
    written = set(res.meta) - {'mine'}
    assert written <= set(SOLVER_META), written - set(SOLVER_META)
    assert res.meta['mine'] == 3
