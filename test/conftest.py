"""Shared fixtures of the ROS tests: discovery on this machine, one domain id per module.

Each ROS test module gets a ROS_DOMAIN_ID of its own in 71..90 (its DOMAINS entry
if free): the id is held with an exclusive lock file under $TMPDIR for as long as
the module runs, so two pytest sessions on this machine (two engineers running the
suite at once) never share a domain. ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keeps
all DDS traffic on this machine. Child processes inherit both through ``ros_env``.
"""
from __future__ import annotations

import fcntl
import os
import sys
import tempfile
import threading
import zlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DOMAINS = {'test_ros_nodes': 71, 'test_ros_system': 72, 'test_mcap_recorder': 73,
           'test_colcon': 74, 'test_ros_convert': 75, 'test_mcap_bag': 76}


FREE = range(71, 91)


def _domain(module_name: str) -> int:
    short = module_name.rsplit('.', 1)[-1]
    return DOMAINS.get(short, FREE[zlib.crc32(short.encode()) % len(FREE)])


def _acquire_domain(preferred: int):
    """(domain id, open lock file) for the first free id, the preferred one first."""
    folder = Path(tempfile.gettempdir()) / 'stableinv_ros_domains'
    folder.mkdir(exist_ok=True)
    for i in [preferred] + [d for d in FREE if d != preferred]:
        f = open(folder / f'{i}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return i, f
        except BlockingIOError:
            f.close()
    raise RuntimeError(f'every ROS domain id in {FREE.start}..{FREE.stop - 1} is in use')


@pytest.fixture(scope='module')
def ros_env(request):
    """Environment of this module's ROS processes (also exported to os.environ)."""
    domain, lock = _acquire_domain(_domain(request.module.__name__))
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(domain),
           'PYTHONPATH': os.pathsep.join(p for p in (str(REPO), os.environ.get('PYTHONPATH'))
                                         if p),
           'PYTHONUNBUFFERED': '1', 'MPLBACKEND': 'Agg'}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    yield dict(os.environ)
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    lock.close()


@pytest.fixture
def ros_context(ros_env):
    """A fresh rclpy Context per test, shut down afterwards."""
    import rclpy
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


class Spinner:
    """Spin nodes in a background executor (MultiThreadedExecutor) of one context."""

    def __init__(self, ctx, *nodes, threads=4):
        from rclpy.executors import MultiThreadedExecutor
        self.ctx, self.nodes = ctx, list(nodes)
        self.executor = MultiThreadedExecutor(num_threads=threads, context=ctx)
        for n in self.nodes:
            self.executor.add_node(n)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        from rclpy.executors import ExternalShutdownException
        try:
            while not self._stop.is_set() and self.ctx.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def stop(self):
        # Stop handing out callbacks, let the ones in the thread pool finish, and only
        # then shut the executor down: rclpy 7.1.6's Executor.shutdown neither waits
        # for them (it sets _is_shutdown before it tests it) nor keeps the guard
        # condition they trigger when done (InvalidHandle, printed at exit as
        # 'exception was never retrieved').
        self._stop.set()
        self.thread.join(timeout=5.0)
        pool = getattr(self.executor, '_executor', None)
        if pool is not None:
            pool.shutdown(wait=True)
        self.executor.shutdown(timeout_sec=5.0)
        for n in self.nodes:
            n.destroy_node()


@pytest.fixture
def spinner(ros_context):
    made = []

    def make(*nodes, threads=4):
        s = Spinner(ros_context, *nodes, threads=threads)
        made.append(s)
        return s
    yield make
    for s in made:
        s.stop()


def wait_until(predicate, timeout, step=0.02):
    """Poll ``predicate`` until true or ``timeout`` seconds; returns its last value."""
    import time
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return predicate()


@pytest.fixture
def python():
    return sys.executable


@pytest.fixture
def cpu_hogs():
    """Two processes that burn a core each (ordinary scheduling), killed by pid after."""
    import subprocess
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(max(2, os.cpu_count() or 2))]
    yield [h.pid for h in hogs]
    for h in hogs:
        h.kill()
        h.wait(timeout=10)


def fifo_permitted() -> str:
    """'' where this process may use SCHED_FIFO, else the OS's reason."""
    import threading
    why = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except (AttributeError, OSError) as exc:
            why.append(f'SCHED_FIFO not permitted here: {exc}')
    t = threading.Thread(target=probe)   # a throwaway thread: the test's stay ordinary
    t.start()
    t.join()
    return why[0] if why else ''
