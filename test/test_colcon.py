"""colcon build of a copy of the package: the layout `ros2 run` needs, and params files."""
from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
EXES = ('solver_node', 'plant_node', 'player_node', 'recorder_node')
pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory, ros_env):
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'stableinv_ros'
    src.mkdir(parents=True)
    for name in ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'stableinv_ros', 'config',
                 'launch', 'scripts'):
        p = REPO / name
        (shutil.copytree(p, src / name, ignore=shutil.ignore_patterns('__pycache__'))
         if p.is_dir() else shutil.copy2(p, src / name))
    colcon = Path(sys.executable).parent / 'colcon'
    env = {k: v for k, v in ros_env.items() if k != 'PYTHONPATH'}
    listing = subprocess.run([str(colcon), 'list', '--base-paths', str(ws / 'src')],
                             capture_output=True, text=True, env=env, cwd=ws, timeout=120)
    assert '(ros.ament_python)' in listing.stdout, listing.stdout + listing.stderr
    build = subprocess.run([str(colcon), 'build', '--base-paths', str(ws / 'src'),
                            '--build-base', str(ws / 'build'), '--install-base',
                            str(ws / 'install')],
                           capture_output=True, text=True, env=env, cwd=ws, timeout=200)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    return ws


def _installed_env(ws, ros_env):
    """What `source install/setup.bash` gives: the workspace on AMENT_PREFIX_PATH/PYTHONPATH."""
    env = dict(ros_env)
    prefix = ws / 'install' / 'stableinv_ros'
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / \
        'site-packages'
    env['AMENT_PREFIX_PATH'] = str(prefix)
    env['PYTHONPATH'] = str(site)
    return env


def _ros2_run_lookup(env, exe):
    """The lookup `ros2 run stableinv_ros <exe>` does (ament index, then lib/<pkg>/<exe>)."""
    code = ('import os, sys; from ament_index_python.packages import get_package_prefix; '
            'p = get_package_prefix("stableinv_ros"); '
            f'x = os.path.join(p, "lib", "stableinv_ros", "{exe}"); '
            'print(x if os.path.isfile(x) and os.access(x, os.X_OK) else "")')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_colcon_installs_every_executable_and_the_index_marker(workspace, ros_env):
    prefix = workspace / 'install' / 'stableinv_ros'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'stableinv_ros').is_file()
    assert (prefix / 'share' / 'stableinv_ros' / 'package.xml').is_file()
    for name in EXES:
        assert (prefix / 'share' / 'stableinv_ros' / 'config' / f'{name}.yaml').is_file()
    assert (prefix / 'share' / 'stableinv_ros' / 'launch' / 'stableinv_demo.launch.py').is_file()
    env = _installed_env(workspace, ros_env)
    for exe in EXES:
        found = _ros2_run_lookup(env, exe)
        assert found == str(prefix / 'lib' / 'stableinv_ros' / exe), (exe, found)


def test_installed_executables_run_with_params_files(workspace, ros_env, tmp_path):
    env = _installed_env(workspace, ros_env)
    share = workspace / 'install' / 'stableinv_ros' / 'share' / 'stableinv_ros' / 'config'
    procs = []
    for exe in EXES:
        extra = ['-p', f'output:={tmp_path / "x.mcap"}'] if exe == 'recorder_node' else []
        log = open(tmp_path / f'{exe}.log', 'wb')
        procs.append((exe, subprocess.Popen(
            [_ros2_run_lookup(env, exe), '--ros-args', '--params-file',
             str(share / f'{exe}.yaml'), *extra], env=env, cwd=tmp_path, stdout=log,
            stderr=subprocess.STDOUT), log))
    # the solver answers its parameters from the file: ask through the ROS graph
    code = '''
import sys, time
stage = lambda what: print(f"probe: {what} at {time.monotonic():.1f}", file=sys.stderr, flush=True)
stage("start")
import rclpy
from rcl_interfaces.srv import GetParameters
rclpy.init(); n = rclpy.create_node("probe")
stage("node created")
c = n.create_client(GetParameters, "/solver_node/get_parameters")
assert c.wait_for_service(timeout_sec=30), "no solver"
stage("service found")
f = c.call_async(GetParameters.Request(names=["model", "z_end_deg"]))
rclpy.spin_until_future_complete(n, f, timeout_sec=10)
v = f.result().values; print(v[0].string_value, v[1].double_value)
import stableinv_ros; print(stableinv_ros.__file__)
'''
    try:
        try:
            out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                                 env=env, cwd=tmp_path, timeout=90)
        except subprocess.TimeoutExpired as exc:   # say where the probe was, and the solver
            raise AssertionError(
                f'the parameter probe did not finish in 90 s; its stages: {exc.stderr!r}; '
                'solver log: ' + (tmp_path / 'solver_node.log').read_text()[-1500:]) from None
        assert out.returncode == 0, out.stderr[-2000:]
        first, where = out.stdout.split('\n')[:2]
        assert first == 'ancf 30.0'
        assert str(workspace / 'install') in where     # the installed copy, not the repo
        time.sleep(0.5)
        for exe, proc, _ in procs:
            assert proc.poll() is None, (exe, (tmp_path / f'{exe}.log').read_text())
    finally:
        for _, proc, log in procs:
            proc.send_signal(signal.SIGINT)
        codes = {}
        deadline = time.monotonic() + 60.0
        for exe, proc, _ in procs:
            try:
                codes[exe] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:   # say which one, with its log, then end it
                codes[exe] = 'still running 60 s after SIGINT: ' + \
                    (tmp_path / f'{exe}.log').read_text()[-1500:]
                proc.kill()
                proc.wait(timeout=10)
        for _, _, log in procs:
            log.close()
    assert codes == {exe: 0 for exe in EXES}, codes
    for exe in EXES:
        assert 'Traceback' not in (tmp_path / f'{exe}.log').read_text()


def test_stableinv_is_on_path_after_sourcing_the_install(workspace, ros_env):
    """`source install/setup.bash` (the real script colcon wrote) puts `stableinv` on PATH."""
    env = {k: v for k, v in ros_env.items() if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    env['PATH'] = '/usr/bin:/bin'      # no venv on PATH: only what the install adds
    script = (f'source {workspace / "install" / "setup.bash"} && command -v stableinv && '
              'stableinv --help && stableinv report /nonexistent.mcap; echo "rc=$?"')
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, env=env,
                         cwd=workspace, timeout=120)
    lines = out.stdout.splitlines()
    assert lines and lines[0] == str(workspace / 'install' / 'stableinv_ros' / 'bin' /
                                     'stableinv'), out.stdout + out.stderr
    assert 'usage: stableinv' in out.stdout and 'repair' in out.stdout
    assert lines[-1] == 'rc=6' and 'does not exist' in out.stderr, out.stdout + out.stderr


def test_out_of_range_parameter_in_a_params_file_is_refused(workspace, ros_env, tmp_path):
    env = _installed_env(workspace, ros_env)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plant_node:\n  ros__parameters:\n    step: 5.0\n')
    proc = subprocess.run([_ros2_run_lookup(env, 'plant_node'), '--ros-args', '--params-file',
                           str(bad)], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'plant_node: error:' in proc.stderr and 'step' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_unknown_executor_is_refused_with_the_choices(workspace, ros_env):
    env = _installed_env(workspace, ros_env)
    for exe in ('plant_node', 'player_node'):
        proc = subprocess.run([_ros2_run_lookup(env, exe), '--ros-args', '-p',
                               'executor:=multi'], env=env, capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert f'{exe}: error:' in proc.stderr and 'executor' in proc.stderr
        assert 'single_threaded' in proc.stderr and 'events' in proc.stderr
        assert 'Traceback' not in proc.stderr


def test_launch_file_is_valid_python_that_starts_the_four_nodes():
    import ast
    path = REPO / 'launch' / 'stableinv_demo.launch.py'
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    executables = {kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                   for kw in n.keywords if kw.arg == 'executable'}
    assert executables == set(EXES)


def test_launch_arguments_set_the_solver_arm_and_the_plant_arm_independently(monkeypatch):
    """Run the launch file against stand-ins of launch / launch_ros (no ros2launch here)."""
    import runpy
    import types

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Config(Recorded):
        def perform(self, context):
            return context.get(self.args[0], '')

    mods = {'launch': types.SimpleNamespace(LaunchDescription=Recorded),
            'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=Recorded,
                                                    OpaqueFunction=Recorded),
            'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=Config),
            'launch_ros.actions': types.SimpleNamespace(Node=Recorded),
            'ament_index_python.packages': types.SimpleNamespace(
                get_package_share_directory=lambda name: '/share/' + name)}
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns = runpy.run_path(str(REPO / 'launch' / 'stableinv_demo.launch.py'))
    desc = ns['generate_launch_description']()
    args = {a.args[0] for a in desc.args[0] if a.args and isinstance(a.args[0], str)}
    assert {'tip_mass', 'plant_tip_mass', 'gravity', 'plant_youngs_modulus'} <= args
    opaque = next(a for a in desc.args[0] if 'function' in a.kwargs)
    nodes = opaque.kwargs['function']({'model': 'ancf', 'tip_mass': '3.7', 'gravity': '9.81',
                                       'plant_tip_mass': '4.0'}, *opaque.kwargs['args'])
    params = {n.kwargs['name']: n.kwargs['parameters'][1] for n in nodes}
    assert params['solver_node'] == {'model': 'ancf', 'tip_mass': 3.7, 'gravity': 9.81}
    assert params['plant_node'] == {'model': 'ancf', 'tip_mass': 4.0, 'gravity': 9.81}


#: where a shipped params file deliberately differs from the node's declared default
PARAMS_FILE_CHOICES = {('plant_node', 'lockstep'): True,       # the demo's closed loop
                       ('player_node', 'use_sim_time'): True,  # ticks on the plant's clock
                       ('recorder_node', 'use_sim_time'): True}


def test_params_files_hold_the_declared_defaults():
    """config/*.yaml is what ``ros2 run ... --params-file`` users start with: every value
    is one the node declares, equal to its default unless chosen above (a stale
    ``substeps: 4`` had run the plant at four 0.25 ms steps per tick, slower than the
    automatic default the README measures)."""
    import importlib

    import yaml

    from stableinv_ros import params as P
    root = Path(__file__).resolve().parents[1] / 'config'
    files = sorted(root.glob('*_node.yaml'))
    assert [f.stem for f in files] == ['plant_node', 'player_node', 'recorder_node',
                                       'solver_node']
    for f in files:
        node = f.stem
        values = yaml.safe_load(f.read_text())[node]['ros__parameters']
        mod = importlib.import_module(f'stableinv_ros.nodes.{node}')
        declared = {p.name: p.default for p in (*getattr(mod, 'PARAMS', ()),
                                                *getattr(mod, 'ARM', ()),
                                                *getattr(mod, 'NODE_PARAMS', ()))}
        if node == 'solver_node':
            declared.update({n: P.get(n).default for n in mod.PROBLEM})
        for name, value in values.items():
            if (node, name) in PARAMS_FILE_CHOICES:
                assert value == PARAMS_FILE_CHOICES[node, name], (node, name)
                continue
            assert name in declared, f'{node}: {name} is not a parameter of the node'
            default = declared[name]
            if isinstance(default, tuple):      # array parameters: a YAML list
                default = list(default)
            assert value == default, f'{node}: {name} = {value!r}, default {default!r}'
