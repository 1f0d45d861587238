"""The robustness study: feedforwards on a mismatched plant, against input-shaping theory."""
from __future__ import annotations

import json
import math

import pytest

from stableinv_ros.cli import main as cli_main
from stableinv_ros.errors import ParameterError
from stableinv_ros.robustness import RobustnessStudy, robustness_study


@pytest.fixture(scope='module')
def study():
    return robustness_study(ratios=(1.0, 1.2), payload_changes=())


def _row(study, r, method):
    return next(x for x in study.rows if x['sweep'] == 'frequency' and x['mismatch'] == r
                and x['method'] == method)


def test_stable_inversion_tracks_the_nominal_plant(study):
    si10 = _row(study, 1.0, 'SI10')
    assert si10['max_error_motion_deg'] < 5e-3 and si10['residual_deg'] < 5e-3
    assert si10['settling_time_s'] is not None
    # the paper's figure for 4 elements on the 10-element plant (0.116 deg)
    assert _row(study, 1.0, 'SI4')['max_error_motion_deg'] == pytest.approx(0.116, abs=0.01)


def test_shaped_rigid_inputs_follow_the_textbook_residual_vibration(study):
    """On the ANCF arm, V = residual(shaped) / residual(rigid) on the same plant is the
    single-mode V of the shaper (Singer & Seering): ZV |cos(pi r / 2)|, ZVD cos^2 at
    r = 1.2; ZV, ZVD ~0 and EI = V_tol = 5 % at r = 1."""
    rigid = {r: _row(study, r, 'rigid')['residual_deg'] for r in (1.0, 1.2)}
    V = lambda m, r: _row(study, r, m)['residual_deg'] / rigid[r]  # noqa: E731
    assert V('ZV', 1.0) < 2e-3 and V('ZVD', 1.0) < 2e-3
    assert V('EI', 1.0) == pytest.approx(0.05, abs=3e-3)
    assert V('ZV', 1.2) == pytest.approx(abs(math.cos(math.pi * 1.2 / 2)), rel=0.05)
    assert V('ZVD', 1.2) == pytest.approx(math.cos(math.pi * 1.2 / 2) ** 2, rel=0.05)


def test_shaped_commands_end_later_by_the_shaper_length(study):
    f1 = study.f1_hz
    assert f1 == pytest.approx(1.6649, rel=1e-3)
    assert _row(study, 1.0, 'ZV')['command_end_s'] == pytest.approx(1.0 + 0.5 / f1, rel=1e-9)
    for m in ('ZVD', 'EI'):
        assert _row(study, 1.0, m)['command_end_s'] == pytest.approx(1.0 + 1 / f1, rel=1e-9)
    # stable inversion moves first: its pre-actuation starts before t0
    assert _row(study, 1.0, 'SI10')['first_motion_s'] < -0.1
    assert _row(study, 1.0, 'rigid')['first_motion_s'] >= 0.0


def test_crossing_walks_out_from_nominal_and_interpolates():
    rows = []
    for x, a, b in ((0.8, 3.0, 1.0), (0.9, 0.5, 1.5), (1.0, 0.0, 1.0), (1.1, 0.5, 1.0),
                    (1.2, 0.9, 1.0)):
        rows += [{'sweep': 'frequency', 'mismatch': x, 'method': 'SI4', 'residual_deg': a},
                 {'sweep': 'frequency', 'mismatch': x, 'method': 'ZVD', 'residual_deg': b}]
    s = RobustnessStudy(nominal={}, f1_hz=1.0, zeta1=0.0, rows=rows, feedforwards={})
    below, above = s.crossing('frequency', 'residual_deg', 'SI4', 'ZVD')
    # d = a - b - tie: -1.005 at 0.9, +1.995 at 0.8 -> 0.9 - 0.1 * 1.005 / 3.0
    assert below == pytest.approx(0.9 - 0.1 * 1.005 / 3.0)
    assert above is None
    rows[4]['residual_deg'] = 2.0        # worse already at nominal
    s = RobustnessStudy(nominal={}, f1_hz=1.0, zeta1=0.0, rows=rows, feedforwards={})
    assert s.crossing('frequency', 'residual_deg', 'SI4', 'ZVD') == (1.0, 1.0)


def test_cli_study_robustness_json_without_solves(capsys):
    rc = cli_main(['study', 'robustness', '--ratios', '0.9', '1.1', '--payload-changes',
                   '--methods', 'rigid', 'ZV', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and {r['method'] for r in out['rows']} == {'rigid', 'ZV'}
    assert len(out['rows']) == 4
    rc = cli_main(['study', 'robustness', '--ratios', '9', '--methods', 'rigid'])
    assert rc != 0 and 'frequency ratios must be in [0.2, 5]' in capsys.readouterr().err


@pytest.mark.parametrize('kw, message', [
    ({'t_after': -1.0}, r't_after must be in \[0.1, 60\] s'),
    ({'t_after': float('nan')}, r't_after must be finite \[s\]'),
    ({'plant_elements': 0}, r'plant_elements must be >= 1 and <= 200, got 0'),
    ({'methods': ()}, 'methods must name at least one of'),
])
def test_bad_study_arguments_are_refused_before_any_solve(kw, message, monkeypatch):
    """Before: t_after < 0 ended in simulate's 't_end must be >' (or a NaN residual when
    the window ended inside a command), plant_elements = 0 only after both inversions,
    and no methods in a ValueError from max()."""
    import stableinv_ros.robustness as rb

    def no_solve(*a, **k):
        raise AssertionError('a feedforward was designed')

    monkeypatch.setattr(rb, 'stable_inversion', no_solve)
    with pytest.raises(ParameterError, match=message):
        robustness_study(ratios=(1.0,), payload_changes=(), **kw)


def test_the_residual_is_measured_only_after_the_command_ends():
    """figures() refuses a simulation that stops before the command's end instead of
    reporting a residual over no samples (it was NaN)."""
    import numpy as np

    from stableinv_ros.robustness import Feedforward, figures
    from stableinv_ros.trajectories import RestToRest

    z_d = RestToRest.from_degrees(0.0, 30.0, 1.0)
    t = np.linspace(0.0, 1.5, 151)
    sim = type('Sim', (), {'t': t, 'z': z_d(t)})()
    ff = Feedforward('rigid', t, z_d(t, 1), 1.0)
    fig = figures(sim, z_d, ff, 1.0)
    assert fig['residual_deg'] == pytest.approx(0.0, abs=1e-12)
    assert fig['max_error_motion_deg'] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match='before the command does'):
        figures(sim, z_d, Feedforward('rigid', t, z_d(t, 1), 2.0), 1.0)


def test_crossings_are_reported_only_for_methods_that_ran():
    """--methods rigid printed 'SI4_vs_ZVD_...: none / none' for methods never run."""
    from stableinv_ros.robustness import RobustnessStudy
    rows = [{'sweep': 'frequency', 'mismatch': 1.0, 'method': 'rigid',
             'max_error_motion_deg': 5.0, 'residual_deg': 1.4, 'settling_time_s': None}]
    study = RobustnessStudy(nominal={'youngs_modulus': 1.2e7, 'tip_mass': 3.69}, f1_hz=0.956,
                            zeta1=0.0, rows=rows, feedforwards={})
    assert study.as_dict()['crossings_vs_ZVD'] == {}
    assert 'worse than ZVD' not in study.format()
    both = rows + [{**rows[0], 'method': m} for m in ('SI4', 'ZVD')]
    d = RobustnessStudy(nominal=study.nominal, f1_hz=0.956, zeta1=0.0, rows=both,
                        feedforwards={}).as_dict()['crossings_vs_ZVD']
    assert set(d) == {f'SI4_vs_ZVD_{m}_frequency' for m in
                      ('residual_deg', 'max_error_motion_deg', 'settling_time_s')}
