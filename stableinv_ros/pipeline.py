"""The main job: solve, stream into the plant, record, report.

``run_pipeline(...)`` starts the four nodes as separate processes on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and one ``ROS_DOMAIN_ID`` for all of
them), asks ``solver_node`` for the feedforward through ``~/compute``, lets
``player_node`` stream it into ``plant_node`` on the plant's clock while
``recorder_node`` writes every topic to one MCAP file, then stops everything
(SIGINT, bounded wait, SIGTERM, SIGKILL) and returns the report of the recording.

    python -m stableinv_ros.pipeline [--model two_arm|ancf] [--output out/demo_run.mcap]

Before it stops the nodes, the run waits (bounded) until the recorder has written
every command the player reports sent and the plant reports every one received;
a run whose recording still has holes is reported as incomplete (no figures) and
``main`` exits with code 8.

This module does not import rclpy itself; the client that calls the services
lives in ``stableinv_ros.nodes.orchestrator`` and runs in a child process too.
"""
from __future__ import annotations

import signal
import sys

#: the stop signal that came, set by ``_on_stop_signal`` and raised by ``_check_stop`` at
#: the next point of the run that can stop cleanly (a KeyboardInterrupt raised inside a
#: lazy import, e.g. of yaml, left it half initialised: 'partially initialized module
#: yaml has no attribute error', a traceback instead of the report)
_STOP: list = []


def _on_stop_signal(signum, frame):
    _STOP.append(signum)


if __name__ == '__main__' and '--client' not in sys.argv:
    # before the imports below (numpy: 0.3 s): a Ctrl-C there was Python's traceback
    for _sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_sig, _on_stop_signal)

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from . import params as P
from .errors import IncompleteRunError, ParameterError, StableInvError
from .params import Param
from .recording.stream import RATE_MAX_HZ, RATE_MIN_HZ

DEFAULT_OUTPUT = 'out/demo_run.mcap'
DEFAULT_MODEL = 'ancf'
DEFAULT_ELEMENTS = 10        # ANCF: the plant's mesh, and the inverse model's unless given
COMMAND_TOPICS = {'ancf': '/velocity_controller/commands', 'two_arm': '/effort_controller/commands'}
_REPO = Path(__file__).resolve().parent.parent


class PipelineError(StableInvError):
    exit_code = 7


def _env(domain_id):
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(_REPO), env.get('PYTHONPATH')) if p)
    env.setdefault('MPLBACKEND', 'Agg')
    env['PYTHONUNBUFFERED'] = '1'
    return env


#: the run streams ahead of the clock: 20 samples (20 ms at 1 kHz), /clock every 5 steps
#: meanwhile -- RTF 1.00 mean at 1 kHz on the 10-element plant, 0.65 in the lockstep
DEFAULT_LEAD = 20
DEFAULT_CLOCK_DIVIDER = 5

def _ros_args(params: dict, remaps=()):
    args = ['--ros-args']
    for k, v in params.items():
        if isinstance(v, bool):
            v = 'true' if v else 'false'
        elif isinstance(v, float):
            v = repr(v)
        elif isinstance(v, str) and v == '':
            v = "''"  # an empty string in the YAML the rcl argument parser reads
        elif isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v):
            v = '[' + ', '.join(repr(x) for x in v) + ']'          # a string array
        elif isinstance(v, (list, tuple)):
            v = '[' + ', '.join(repr(float(x)) for x in v) + ']'   # a double array
        args += ['-p', f'{k}:={v}']
    for a, b in remaps:
        args += ['-r', f'{a}:={b}']
    return args


def stop_process(proc, name='', sigint_wait=8.0, sigterm_wait=4.0):
    """SIGINT, wait; SIGTERM, wait; SIGKILL. Returns the exit code."""
    if proc.poll() is not None:
        return proc.returncode
    for sig, wait in ((signal.SIGINT, sigint_wait), (signal.SIGTERM, sigterm_wait)):
        try:
            proc.send_signal(sig)
            return proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            return proc.poll()
    proc.kill()
    return proc.wait(timeout=5.0)


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM ignored while the nodes are being stopped: a second Ctrl-C there
    left the nodes still running (the main thread only; the nodes, started before, keep
    their own handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM to the pipeline (``main``): the nodes are stopped, the run
    reported. ``signum`` says which."""

    def __init__(self, signum=signal.SIGINT):
        super().__init__(signum)
        self.signum = signum


def _check_stop():
    """Raise Interrupted if a stop signal came (only ``main`` installs the handlers)."""
    if _STOP:
        raise Interrupted(_STOP[0])


#: [s] from SIGINT to SIGTERM for the recorder: more than its longest drain
RECORDER_STOP_WAIT = 25.0


class Processes:
    """Child processes with their logs; ``stop()`` in reverse start order."""

    def __init__(self, env, log_dir):
        self.env, self.log_dir = env, Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs = []

    def start(self, name, argv):
        log = open(self.log_dir / f'{name}.log', 'wb')
        proc = subprocess.Popen([sys.executable, *argv], env=self.env, stdout=log,
                                stderr=subprocess.STDOUT, cwd=os.getcwd())
        self.procs.append((name, proc, log))
        return proc

    def check_alive(self):
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                raise PipelineError(f'{name} exited early with code {proc.returncode}: '
                                    f'{self.tail(name)}')

    def tail(self, name, n=1500):
        try:
            return (self.log_dir / f'{name}.log').read_text(errors='replace')[-n:]
        except OSError:
            return ''

    def stop(self, names=None):
        codes = {}
        for name, proc, log in reversed(self.procs):
            if names is None or name in names:
                # the recorder's drain may wait for the reliable repair of what the
                # transport dropped (recorder_node.DRAIN_LIMIT, 15 s): no SIGKILL before
                wait = RECORDER_STOP_WAIT if name == 'recorder_node' else 8.0
                codes[name] = stop_process(proc, name, sigint_wait=wait)
                log.close()
        return codes


#: the run's own settings, checked before any node starts (with the nodes' ranges: a bad
#: --rate used to fail only once the player had started, 5 s in, with exit 7, and 0 was
#: a ZeroDivisionError)
_RUN_SETTINGS = {
    'rate': Param('rate', float, 1000.0, 'Hz', RATE_MIN_HZ, RATE_MAX_HZ),
    'real_time_factor': Param('rtf', float, 1.0, '', 0.0, 1000.0),
    'settle': Param('settle', float, 1.0, 's', 0.0, 600.0),
    'timeout': Param('timeout', float, 600.0, 's', 0.0, 86400.0, min_exclusive=True),
    'lead': Param('lead', int, DEFAULT_LEAD, 'samples', 0, 10000),
    'clock_divider': Param('clock_divider', int, DEFAULT_CLOCK_DIVIDER, '', 1, 1000),
    'thread_priority': Param('thread_priority', int, 0, '', 0, 99),
}


def _checked_output(output) -> Path:
    """The recording's path, resolved; ParameterError unless it can be a file."""
    if not str(output).strip():
        raise ParameterError('output must name an .mcap file, got an empty string')
    path = Path(output).resolve()
    if path.is_dir():
        raise ParameterError(f'output must be a file, {str(path)!r} is a folder')
    if path.exists() and not path.is_file():
        raise ParameterError(f'output must be a regular file, {str(path)!r} is not one')
    return path


def run_pipeline(output=DEFAULT_OUTPUT, model=DEFAULT_MODEL, problem=None, rate=1000.0,
                 sample_at='midpoint',
                 real_time_factor=1.0, lockstep=True, settle=1.0, domain_id=None,
                 plant_elements=None, cache_dir='', log_dir=None, timeout=600.0,
                 record_sim_time=True, offline=False, thread_priority=0,
                 node_params=None, plant_params=None, lead=DEFAULT_LEAD,
                 clock_divider=DEFAULT_CLOCK_DIVIDER, verbose=True) -> dict:
    """Run the whole job once; returns the report dict (and 'output', 'solver', 'log_dir').

    ``problem``: further solver parameters (params.py names); ``model`` picks the
    inverse model and the plant ('two_arm' or 'ancf'). ANCF: the plant has
    ``plant_elements`` elements (default: the inverse model's ``elements``, and both
    default to 10). ``settle``: simulated seconds recorded after the
    stream ends (residual oscillation). ``domain_id``: default $ROS_DOMAIN_ID or 42.
    ``record_sim_time``: log times of the recording on the plant's clock (default) or,
    False, on the wall clock (what benchmarks/stream.py measures jitter with).
    ``rate``/``sample_at``: streaming rate [Hz] and where in each hold interval the
    sample takes u_ffw (see ``stableinv_ros.recording.stream``); the plant's step is
    1/rate.
    ``thread_priority``: SCHED_FIFO priority of plant and player (0 = ordinary, the
    default; README "Reliability").
    ``lead``/``clock_divider``: the player sends its samples ``lead`` samples ahead,
    stamped, and the plant ticks /clock every ``clock_divider`` steps meanwhile
    (README "Why the 10-element plant ..."; lead 0 = the serial lockstep).
    ``node_params``: further parameters per node, e.g. {'plant_node': {'substeps': 4}}.
    ``plant_params``: the plant's own physical parameters (params.py names, e.g.
    {'youngs_modulus': 1.44e7, 'tip_mass': 1.0}); by default the plant is the same
    arm as the inverse model (with ``plant_elements``).
    ``offline``: also simulate the solver's result offline (linear interpolation of
    its samples) and report max |z_closed - z_offline| (``closed_loop_vs_offline_max_deg``).
    """
    from .recording.analysis import metrics, run_data

    _check_stop()
    given = dict(rate=rate, real_time_factor=real_time_factor, settle=settle, timeout=timeout,
                 lead=lead, clock_divider=clock_divider, thread_priority=thread_priority)
    checked = {k: _RUN_SETTINGS[k].check(v) for k, v in given.items()}
    rate, real_time_factor, settle, timeout = (checked[k] for k in
                                               ('rate', 'real_time_factor', 'settle', 'timeout'))
    lead, clock_divider, thread_priority = (checked[k] for k in
                                            ('lead', 'clock_divider', 'thread_priority'))
    output = _checked_output(output)
    values = dict(problem or {})
    values['model'] = model
    if plant_elements is None:
        plant_elements = values.get('elements', DEFAULT_ELEMENTS)
    plant_elements = P.get('elements').check(plant_elements)
    values.setdefault('elements', plant_elements)
    values = P.validate(values)
    arm = {k: values[k] for k in P.ARM_PARAMS[model] if k in values and k != 'elements'}
    arm.update(P.validate(dict(plant_params or {})))
    arm.pop('elements', None)
    domain_id = int(domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', 42))
    if not 0 <= domain_id <= 232:
        raise PipelineError(f'domain_id must be 0..232, got {domain_id}')
    output.parent.mkdir(parents=True, exist_ok=True)
    if output.exists():
        output.unlink()
    own_log_dir = not log_dir
    log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='stableinv_run_'))
    say = print if verbose else (lambda *a, **k: None)
    procs = Processes(_env(domain_id), log_dir)   # creates log_dir
    sim = {'use_sim_time': True}
    extra = {k: dict(v) for k, v in (node_params or {}).items()}
    cmd_topic = COMMAND_TOPICS[model]
    try:
        _check_stop()
        procs.start('recorder_node', ['-m', 'stableinv_ros.nodes', 'recorder_node', *_ros_args(
            {'use_sim_time': bool(record_sim_time), 'output': str(output),
             **extra.get('recorder_node', {})})])
        _check_stop()
        procs.start('plant_node', ['-m', 'stableinv_ros.nodes', 'plant_node', *_ros_args({
            'model': model, 'elements': int(plant_elements), 'real_time_factor':
            float(real_time_factor), 'lockstep': bool(lockstep), 'step': 1.0 / float(rate),
            'thread_priority': int(thread_priority), 'clock_divider': int(clock_divider),
            **arm, **extra.get('plant_node', {})})])
        _check_stop()
        procs.start('player_node', ['-m', 'stableinv_ros.nodes', 'player_node', *_ros_args(
            {**sim, 'rate': float(rate), 'sample_at': sample_at, 'min_subscribers': 2,
             'thread_priority': int(thread_priority), 'lead': int(lead),
             **extra.get('player_node', {})},
            remaps=[('/player_node/feedforward', '/solver_node/feedforward')])])
        _check_stop()
        procs.start('solver_node', ['-m', 'stableinv_ros.nodes', 'solver_node', *_ros_args(
            {**values, 'cache_dir': cache_dir, **extra.get('solver_node', {})})])
        # its own session: a Ctrl-C at the terminal reaches the pipeline, which stops it
        # (one during the client's imports printed a KeyboardInterrupt traceback)
        client = subprocess.Popen(
            [sys.executable, '-m', 'stableinv_ros.pipeline', '--client',
             '--timeout', str(timeout), '--settle', str(settle), '--rtf', str(real_time_factor),
             '--command-topic', cmd_topic],
            env=procs.env, stdout=open(log_dir / 'client.out', 'wb'),
            stderr=open(log_dir / 'client.log', 'wb'), start_new_session=True)
        deadline = time.monotonic() + timeout + 120
        try:
            while client.poll() is None:
                _check_stop()
                procs.check_alive()          # a node that died ends the run at once
                if time.monotonic() > deadline:
                    raise PipelineError(f'the run did not finish within {timeout + 120:g} s')
                time.sleep(0.1)
        finally:
            if client.poll() is None:
                # SIGTERM first: the client holds nothing to close, and a SIGINT while it
                # still imported printed a KeyboardInterrupt traceback in its log
                client.terminate()
                try:
                    client.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    client.kill()
        client.wait(timeout=10)
        out = (log_dir / 'client.out').read_text(errors='replace')
        err = (log_dir / 'client.log').read_text(errors='replace')
        procs.check_alive()
        if client.returncode != 0:
            raise PipelineError(f'run failed: {err.strip()[-1500:]}')
        info = json.loads(out.strip().splitlines()[-1])
        say(f'solver: {info["solver"]}')
        say(f'player: {info["start"]}')
    except BaseException:
        with _signals_held():
            procs.stop()
        print(f'pipeline: node logs in {log_dir}', file=sys.stderr)   # kept: the run failed
        raise
    with _signals_held():
        codes = procs.stop()
    bad = {k: v for k, v in codes.items() if v not in (0, -2, -15, 130)}
    if bad:
        say(f'warning: exit codes {bad} (logs in {log_dir})')
    _check_stop()
    run = run_data(output)
    rep = metrics(run)
    rep['waited_for_counts'] = info.get('counts')
    if offline:
        rep.update(_offline(run, values, cache_dir, plant_elements, arm))
    rep.update(output=str(output), solver=info['solver'], player=info['player'],
               log_dir=str(log_dir),
               exit_codes=codes, bag_bytes=output.stat().st_size)
    if own_log_dir and rep['complete'] and not bad:
        # a run that went well leaves no temporary folder behind (every run left one)
        shutil.rmtree(log_dir, ignore_errors=True)
        rep['log_dir'] = None
    _check_stop()
    say(format_report(rep))
    return rep


def _offline(run, values, cache_dir, plant_elements, plant_params=None) -> dict:
    """The solver's own result (from its cache, else solved here) simulated offline."""
    from .inversion.solve import problem_from_params, solve
    from .recording.analysis import offline_difference
    from .recording.cache import ResultCache
    from .models.factory import make_model
    full = P.defaults()
    full.update(values)
    result = ResultCache(cache_dir or None).get(full) or solve(problem_from_params(full))
    plant = {**full, **(plant_params or {}), 'elements': plant_elements}
    return offline_difference(run, result, make_model(plant))


def format_report(rep: dict) -> str:
    from .recording.analysis import format_report as figures
    lines = ([f'closed loop vs offline   {rep["closed_loop_vs_offline_max_deg"]:.4f} deg '
              f'({rep["compared_samples"]} samples)']
             if 'closed_loop_vs_offline_max_deg' in rep and rep['complete'] else [])
    return '\n'.join(lines + [
        f'recording: {rep.get("output", "")} ({rep.get("bag_bytes", 0) / 1024:.1f} KiB)',
        figures(rep)])


def _client_main(args) -> int:
    """Child process: drive the run through the services (rclpy lives here only)."""
    from .nodes.orchestrator import run_session

    def steps(c):
        c.wait_for(lambda: c.compute_cli.service_is_ready() and c.start_cli.service_is_ready(),
                   60.0, 'the solver and player services')
        solver = c.compute(timeout=args.timeout)
        c.wait_recording({args.command_topic, '/plant_node/output',
                          '/player_node/desired_output', '/solver_node/feedforward', '/clock'},
                         timeout=30.0)
        c.spin_for(0.5)  # let the recorder's new subscriptions match their publishers
        start = c.start_stream(timeout=30.0)
        total = float(c.player_state().get('samples_total', 0) or 0)
        rtf = args.rtf if args.rtf > 0 else 1.0
        state = c.wait_stream_done(timeout=60.0 + 3.0 * total / 1000.0 / rtf)
        c.spin_for(args.settle / rtf)
        # Stop only once the recorder holds every command the player sent and the
        # plant reports each one received (or the wait ran out: the report says so).
        sent = int(state.get('samples_sent', 0) or 0)
        counts = c.wait_counts(args.command_topic, sent, timeout=20.0)
        return {'solver': solver, 'start': start, 'player': c.player_state(), **counts}

    try:
        info = run_session(steps)
    except StableInvError as exc:
        print(f'{exc}', file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:      # the pipeline stops the run
        print('interrupted', file=sys.stderr)
        return 130
    except RuntimeError as exc:
        # rclpy's own SIGINT/SIGTERM handling shut the context down under a take
        # ('Unable to convert call argument'): a stop, not an error of the run
        import rclpy
        if rclpy.ok():
            raise
        print(f'interrupted ({exc})', file=sys.stderr)
        return 130
    print(json.dumps(info))
    return 0


def _report_interrupted(output, json_out: bool, sigterm: bool, started: float) -> int:
    """After a Ctrl-C or SIGTERM: the nodes are stopped; what the partial recording holds,
    reported as incomplete whatever it holds (the run was cut: no figures), and only a
    recording this run wrote (``started``: wall time of the start; an earlier run's file
    at ``output`` was reported as this one's). Exit code 130 (SIGINT) or 143."""
    from .recording.analysis import format_report as figures
    from .recording.analysis import metrics, report_dict, run_data
    signame = 'SIGTERM' if sigterm else 'SIGINT'
    print(f'pipeline: interrupted ({signame}): the nodes are stopped', file=sys.stderr)
    path = Path(output).resolve()
    rep = None
    if path.is_file() and path.stat().st_mtime >= started:
        try:
            rep = metrics(run_data(path))
        except StableInvError as exc:
            print(f'pipeline: the partial recording {path} cannot be read: {exc}',
                  file=sys.stderr)
    else:
        print('pipeline: nothing was recorded before the interrupt', file=sys.stderr)
    if rep is not None:
        rep['complete'] = False
        rep['incomplete_reasons'] = [f'the run was interrupted ({signame})',
                                     *rep['incomplete_reasons']]
    if rep is not None:
        if json_out:
            print(json.dumps({'interrupted': True, 'output': str(path), **report_dict(rep)},
                             indent=2))
        else:
            print(f'recording: {path} (partial)')
            print(figures(rep))
    return 143 if sigterm else 130


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m stableinv_ros.pipeline', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--output', default=DEFAULT_OUTPUT,
                    help=f'MCAP file to record (default {DEFAULT_OUTPUT})')
    ap.add_argument('--model', default=DEFAULT_MODEL, choices=('two_arm', 'ancf'),
                    help=f'inverse model and plant (default {DEFAULT_MODEL})')
    ap.add_argument('--rate', type=float, default=1000.0, help='streaming rate [Hz]')
    ap.add_argument('--sample-at', default='midpoint', choices=('midpoint', 'start'),
                    help='where in its hold interval each streamed sample takes u_ffw')
    ap.add_argument('--rtf', type=float, default=1.0, help='plant real-time factor (0 = fast)')
    ap.add_argument('--no-lockstep', action='store_true', help='plant does not wait for commands')
    ap.add_argument('--settle', type=float, default=1.0, help='seconds recorded after the stream')
    ap.add_argument('--plant-elements', type=int, default=None,
                    help='ANCF elements of the plant (default: --elements)')
    ap.add_argument('--domain-id', type=int, default=None)
    ap.add_argument('--cache-dir', default='')
    ap.add_argument('--log-dir', default=None)
    ap.add_argument('--timeout', type=float, default=600.0)
    ap.add_argument('--json', action='store_true', help='print the report as JSON')
    ap.add_argument('--offline', action='store_true',
                    help='also compare with an offline simulation of the same feedforward')
    ap.add_argument('--thread-priority', type=int, default=0, metavar='0-99',
                    help='SCHED_FIFO priority of plant and player (0 = ordinary, default)')
    ap.add_argument('--lead', type=int, default=DEFAULT_LEAD, metavar='SAMPLES',
                    help='player: send samples this far ahead, stamped (0 = the serial '
                         f'lockstep; default {DEFAULT_LEAD}, README "Why the 10-element plant")')
    ap.add_argument('--clock-divider', type=int, default=DEFAULT_CLOCK_DIVIDER,
                    dest='clock_divider',
                    help='plant: /clock every this many steps while stamped samples stream '
                         f'(below --lead it costs no round trip; default {DEFAULT_CLOCK_DIVIDER})')
    ap.add_argument('--client', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--command-topic', default='', help=argparse.SUPPRESS)
    problem_names = [p.name for p in P.PARAMS if p.name != 'model']
    P.add_cli_arguments(ap, problem_names, overrides={'elements': DEFAULT_ELEMENTS})
    args = ap.parse_args(argv)
    if args.client:
        return _client_main(args)
    problem = {n: getattr(args, n) for n in problem_names}
    # SIGINT and SIGTERM stop the run at its next clean point (a SIGTERM left every node
    # running, orphans; a Ctrl-C was a traceback); the caller's handlers come back after
    # (main in a test process)
    old = {sig: signal.signal(sig, _on_stop_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run_main(args, problem)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        _STOP.clear()


def _run_main(args, problem) -> int:
    started = time.time() - 1.0               # file times are coarser than this clock
    try:
        rep = run_pipeline(output=args.output, model=args.model, problem=problem, rate=args.rate,
                           sample_at=args.sample_at,
                           real_time_factor=args.rtf, lockstep=not args.no_lockstep,
                           settle=args.settle, domain_id=args.domain_id,
                           plant_elements=args.plant_elements, cache_dir=args.cache_dir,
                           log_dir=args.log_dir, timeout=args.timeout, offline=args.offline,
                           thread_priority=args.thread_priority, verbose=not args.json,
                           lead=args.lead, clock_divider=args.clock_divider)
    except StableInvError as exc:
        print(f'pipeline: error: {exc}', file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        sigterm = isinstance(exc, Interrupted) and exc.signum == signal.SIGTERM
        return _report_interrupted(args.output, args.json, sigterm, started)
    if args.json:
        print(json.dumps(rep, indent=2))
    if not rep['complete']:
        print('pipeline: the run is incomplete: ' + '; '.join(rep['incomplete_reasons'])
              + f' (node logs in {rep["log_dir"]})', file=sys.stderr)
        return IncompleteRunError.exit_code
    return 0


if __name__ == '__main__':
    sys.exit(main())
