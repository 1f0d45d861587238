"""The command line refuses what it would otherwise ignore, overwrite or hang on: one
line naming the flag, exit code 2, nothing written (from a report-only sweep of 644
CLI cases; each case here was a silent exit 0, a traceback or a hang before)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stableinv_ros.cli import main as cli_main

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def result_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('res') / 'ok.npz'
    assert cli_main(['solve', 'two-arm', '--out', str(path)]) == 0
    return path


def _refused(capsys, argv, *words, code=2):
    assert cli_main(argv) == code, argv
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'error: ' in lines[0] and 'Traceback' not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.mark.parametrize('argv, words', [
    # a flag of the other arm was dropped and the default arm solved
    (['solve', 'two-arm', '--length', '5'], ['--length', 'not a parameter of the two-link arm']),
    (['solve', 'ancf', '--link1-length', '5'], ['--link1-length', 'not a parameter of the ANCF']),
    (['solve', 'two-arm', '--elements', '10'], ['--elements']),
    # desired-output flags that contradict each other were settled silently
    (['solve', 'two-arm', '--trajectory', 'waypoints'], ['needs --waypoints-deg']),
    (['solve', 'two-arm', '--dwell-times', '0.5'], ['belong to --waypoints-deg']),
    (['solve', 'two-arm', '--waypoints-deg', '0', '30', '--z-end-deg', '60'],
     ['--z-end-deg', '--waypoints-deg', 'different desired outputs']),
    (['solve', 'two-arm', '--trajectory', 'rest_to_rest', '--waypoints-deg', '0', '10'],
     ['--trajectory rest_to_rest with --waypoints-deg']),
])
def test_flags_the_request_would_ignore_are_refused(tmp_path, capsys, argv, words):
    out = tmp_path / 'o.npz'
    _refused(capsys, argv + ['--out', str(out)], *words)
    assert not out.exists()


def test_simulate_and_study_refuse_the_flags_they_do_not_use(tmp_path, capsys, result_file):
    out = tmp_path / 's.npz'
    _refused(capsys, ['simulate', 'two-arm', '--input', str(result_file), '--z-end-deg', '60',
                      '--out', str(out)], '--z-end-deg', "result's own")
    _refused(capsys, ['simulate', 'ancf', '--input', 'rigid', '--gif', '--out', str(out)],
             '--gif', '--plot')
    assert not out.exists()
    _refused(capsys, ['study', 'two-arm-convergence', '--length', '5'], '--length',
             'not a setting of two-arm-convergence')
    _refused(capsys, ['study', 'two-arm-convergence', '--json'], '--json')
    _refused(capsys, ['study', 'robustness', '--dT', '0.1', '0.2'], '--dT',
             'not a setting of robustness')
    _refused(capsys, ['study', 'robustness', '--methods', 'rigid', '--ratios',
                      '--payload-changes'], 'got 0 (nothing to study)')
    _refused(capsys, ['study', 'robustness', '--methods', 'rigid', '--payload-changes',
                      '--ratios'] + ['0.9'] * 101, '1 to 100 plants', 'got 101')


def test_an_input_is_never_the_output(tmp_path, capsys, result_file):
    same = tmp_path / 'same.npz'
    shutil.copy(result_file, same)
    before = same.read_bytes()
    _refused(capsys, ['simulate', 'two-arm', '--input', str(same), '--out', str(same)],
             'is the input file of --input')
    traj = tmp_path / 'traj.npz'
    t = np.linspace(0.0, 1.0, 21)
    np.savez(traj, t=t, z_deg=30.0 * (35 * t**4 - 84 * t**5 + 70 * t**6 - 20 * t**7))
    traj_bytes = traj.read_bytes()
    _refused(capsys, ['solve', 'two-arm', '--trajectory-file', str(traj), '--out', str(traj)],
             'is the input file of --trajectory-file')
    assert same.read_bytes() == before and traj.read_bytes() == traj_bytes


def test_json_failures_are_json_and_argparse_errors_one_line(tmp_path, capsys):
    assert cli_main(['solve', 'two-arm', '--step', '-1', '--json',
                     '--out', str(tmp_path / 'o.npz')]) == 2
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc == {'error': doc['error'], 'error_type': 'ParameterError', 'exit_code': 2}
    assert 'step must be' in doc['error']
    with pytest.raises(SystemExit) as e:
        cli_main(['solve', 'two-arm', '--step', 'abc', '--out', 'x.npz'])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --step: invalid float value: 'abc'" in err[0], err


def test_bad_result_files_and_recordings_are_refused_in_one_line(tmp_path, capsys,
                                                                  monkeypatch, result_file):
    import stableinv_ros.recording.reader as reader
    data = dict(np.load(result_file))
    np.savez(tmp_path / 'meta.npz', **{**data, 'meta': np.array('{not json')})
    np.savez(tmp_path / 'text.npz', **{**data, 'u': np.array(['a'] * data['u'].size)})
    for name, why in (('meta.npz', "'meta' is not the JSON"), ('text.npz', "'u' holds")):
        _refused(capsys, ['simulate', 'two-arm', '--input', str(tmp_path / name),
                          '--out', str(tmp_path / 's.npz')], why)
    rec = tmp_path / 'run.mcap'
    shutil.copy(REPO / 'bags' / 'demo_run.mcap', rec)

    def unreadable(path, mode='r', *a, **k):
        raise PermissionError(13, 'Permission denied')
    monkeypatch.setattr(reader, 'open', unreadable, raising=False)   # root reads anything
    _refused(capsys, ['report', str(rec)], 'cannot be read: Permission denied', code=6)
    monkeypatch.undo()
    for args, why in ((['--rate', '1e-9'], '--rate must be in [0.001, 1000]'),
                      (['--wait', 'inf'], '--wait must be in [0, 60] s'),
                      (['--topics', '/nope'], '--topics /nope: not in the recording')):
        _refused(capsys, ['replay', str(rec), *args], why)
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    _refused(capsys, ['repair', str(rec), '--out', str(fifo)], 'not a regular file')
    assert not fifo.is_file()         # the rename at the end would have replaced it


def test_python_dash_m_runs_the_command():
    proc = subprocess.run([sys.executable, '-m', 'stableinv_ros.cli', 'solve', 'two-arm',
                           '--step', '-1', '--out', 'x.npz'], capture_output=True, text=True,
                          cwd=REPO, timeout=60)
    assert proc.returncode == 2 and 'step must be' in proc.stderr, proc.stderr


@pytest.mark.parametrize('argv, words', [
    # an empty path was taken as not given: the default motion solved, no plot, the
    # default repair file, all topics replayed; report '' named '.'
    (['solve', 'two-arm', '--trajectory-file', '', '--out', 'o.npz'],
     ['--trajectory-file must name a file or folder, got an empty string']),
    (['solve', 'two-arm', '--out', 'o.npz', '--plot', ''], ['--plot must name']),
    (['repair', 'x.mcap', '--out', ''], ['--out must name']),
    (['report', ''], ['FILE must name']),
    (['replay', 'x.mcap', '--topics', '--wait', '0'], ['--topics must name at least one']),
    # the flag is named, not the parameter it borrows the range of ('pre must be ...')
    (['study', 'two-arm-convergence', '--dT', 'nan', '0.1', '0.2'],
     ['--dT values must be >= 0 and <= 20 s, got nan']),
])
def test_empty_paths_and_borrowed_names_are_refused_by_their_flag(tmp_path, capsys,
                                                                   monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, argv, *words)
    assert not list(tmp_path.iterdir())                  # nothing written


def test_a_csv_without_header_and_a_run_beyond_any_step_say_what_to_do(tmp_path, capsys,
                                                                        result_file):
    """np.savetxt without header: 'repeated column names in the header [...]' where two
    values were equal; t_end 1e300: 'give a step of at least 1e+294 s' (at most 0.1)."""
    t = np.linspace(0.0, 2.0, 201)
    np.savetxt(tmp_path / 'nohead.csv', np.column_stack([t, 0 * t]), delimiter=',')
    _refused(capsys, ['solve', 'two-arm', '--trajectory-file', str(tmp_path / 'nohead.csv'),
                      '--out', str(tmp_path / 'o.npz')], 'has no header row', 't,z_deg')
    line = _refused(capsys, ['simulate', 'two-arm', '--input', str(result_file), '--t-end',
                             '1e300', '--out', str(tmp_path / 's.npz')],
                    'give an earlier t_end (at most')
    assert 'step of at least' not in line
