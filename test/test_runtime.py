"""The process settings a solve runs under (``inversion/runtime.py``): what they switch,
that they are restored, and that they change no number.

glibc's mallinfo2 counts the blocks served by mmap (``hblks``): a large block comes
from a fresh mapping by default and from the heap inside ``keep_freed_memory``
(checked in a fresh interpreter, whose heap holds no free chunks yet).
OpenBLAS's ``openblas_set_num_threads_local`` returns the count it replaces, which
shows the count in force.
"""
from __future__ import annotations

import ctypes
import inspect

import numpy as np
import pytest

from stableinv_ros.inversion import runtime
from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.trajectories import RestToRest


# Run in a fresh interpreter: the heap of the test process holds free chunks from
# earlier tests, and glibc serves a large block from a fitting free chunk whatever the
# mmap threshold says.
_ALLOCATOR_CHECK = r"""
import ctypes, json
import numpy as np
from stableinv_ros.inversion import runtime


class Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ('arena', 'ordblks', 'smblks', 'hblks', 'hblkhd', 'usmblks', 'fsmblks',
                 'uordblks', 'fordblks', 'keepcost')]


info = ctypes.CDLL(None).mallinfo2
info.restype = Mallinfo2


def mapped(nbytes):
    # how many more mmap-served blocks there are while an nbytes array is alive
    before = info().hblks
    a = np.ones(nbytes // 8)
    during = info().hblks
    del a
    return int(during - before)


def rss():
    return int(open('/proc/self/statm').read().split()[1]) * 4096


big = 8 << 20        # 8 MiB: above glibc's 128 KiB threshold
out = {'default': mapped(big)}
with runtime.keep_freed_memory():
    out['inside'] = mapped(big)
    with runtime.keep_freed_memory():
        out['nested'] = mapped(big)
    out['after_inner_exit'] = mapped(big)
    blocks = [np.ones((32 << 20) // 8) for _ in range(4)]     # 128 MiB, touched
    del blocks
    out['rss_kept'] = rss()
out['rss_after'] = rss()
out['restored'] = mapped(big)
out['decorated'] = runtime.keep_freed_memory()(lambda: mapped(big))()
out['after_decorated'] = mapped(big)
out['depth'] = runtime.keep_freed_memory._depth
print(json.dumps(out))
"""


@pytest.fixture(scope='module')
def allocator_check():
    import json
    import subprocess
    import sys

    try:
        ctypes.CDLL(None).mallinfo2
    except AttributeError:
        pytest.skip('not glibc >= 2.33 (no mallinfo2)')
    run = subprocess.run([sys.executable, '-c', _ALLOCATOR_CHECK], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_keep_freed_memory_serves_large_blocks_from_the_heap_and_restores(allocator_check):
    c = allocator_check
    assert c['default'] == 1                      # glibc's default: a fresh mapping
    assert c['inside'] == 0                       # from the heap
    assert c['nested'] == 0 and c['after_inner_exit'] == 0   # the inner exit keeps it
    assert c['restored'] == 1                     # the outermost exit restores
    assert c['decorated'] == 0 and c['after_decorated'] == 1   # as a decorator too
    assert c['depth'] == 0


def test_keep_freed_memory_returns_the_free_memory_on_exit(allocator_check):
    kept, after = allocator_check['rss_kept'], allocator_check['rss_after']
    assert kept - after >= 100 << 20              # the freed 128 MiB go back at the exit


def test_no_huge_pages_restores_numpys_setting():
    from numpy._core.multiarray import _set_madvise_hugepage
    before = _set_madvise_hugepage(True)
    try:
        with runtime.no_huge_pages():
            assert _set_madvise_hugepage(False) is False      # off inside
        assert _set_madvise_hugepage(True) is True            # restored

        @runtime.no_huge_pages()
        def decorated():
            return _set_madvise_hugepage(False)

        assert decorated() is False and decorated() is False  # off in every call
        assert _set_madvise_hugepage(True) is True            # restored after each
    finally:
        _set_madvise_hugepage(before)


def test_single_blas_thread_as_context_and_decorator_sets_one_thread_and_restores():
    setters = runtime.single_blas_thread._find()
    if not setters:
        pytest.skip('no OpenBLAS with openblas_set_num_threads_local in this process')
    count = setters[0]                       # count(k) sets k, returns the count before
    before = count(2)
    try:
        @runtime.single_blas_thread()
        def in_force():
            return count(1)                  # 1 is in force here: setting it changes nothing

        assert in_force() == 1
        assert count(2) == 2                 # restored after the decorated call
        with runtime.single_blas_thread():
            assert in_force() == 1           # nested, a fresh instance per call
            assert count(1) == 1
        assert count(2) == 2                 # restored after the context
    finally:
        count(before)


def test_single_blas_thread_is_restored_by_the_last_exit_whichever_thread_it_is():
    """The wheels' openblas_set_num_threads_local is process-wide: a worker that
    enters after the caller and exits after it must not leave the count at 1."""
    import threading
    setters = runtime.single_blas_thread._find()
    if not setters:
        pytest.skip('no OpenBLAS with openblas_set_num_threads_local in this process')
    count = setters[0]
    before = count(2)
    entered, release, inside = threading.Event(), threading.Event(), []

    def worker():
        with runtime.single_blas_thread():
            entered.set()
            release.wait(10.0)
            inside.append(count(1))
    try:
        ctx = runtime.single_blas_thread()
        ctx.__enter__()
        t = threading.Thread(target=worker)
        t.start()
        assert entered.wait(10.0)
        ctx.__exit__(None, None, None)       # the caller leaves first ...
        release.set()
        t.join(10.0)
        assert inside == [1]                 # ... the worker still ran single-threaded
        assert count(2) == 2                 # and the last exit restored the 2
        assert runtime.single_blas_thread._depth == 0
    finally:
        count(before)


def test_the_runtime_settings_change_no_number(monkeypatch):
    """The memory settings leave u_ffw bitwise the same; the BLAS thread count only to
    round-off (OpenBLAS's threaded kernels may split a sum differently: bitwise on the
    machines of earlier rounds, 1.1e-10 of the peak on an AMD EPYC with its Haswell
    kernels), well inside Newton's xtol of 1e-9."""
    from stableinv_ros.inversion import solve as solve_module

    problem = lambda: Problem(AncfManipulator(elements=2), RestToRest.from_degrees(0, 30, 1.0))
    with_settings = solve(problem())
    # the attempt without its three decorators (single_blas_thread, keep_freed_memory,
    # no_huge_pages)
    bare = inspect.unwrap(solve_module._attempt)
    assert bare is not solve_module._attempt and not hasattr(bare, '__wrapped__')
    peak = np.abs(with_settings.u).max()
    # each memory setting switched off alone (one BLAS thread kept): bitwise the same
    for name in ('keep_freed_memory', 'no_huge_pages'):
        kept = [getattr(runtime, k)() for k in ('keep_freed_memory', 'no_huge_pages')
                if k != name]
        attempt = runtime.single_blas_thread()(bare)
        for setting in kept:
            attempt = setting(attempt)
        monkeypatch.setattr(solve_module, '_attempt', attempt)
        other = solve(problem())
        assert np.array_equal(with_settings.u, other.u), name
        assert with_settings.meta['newton'] == other.meta['newton'] | {
            'time_s': with_settings.meta['newton']['time_s'],
            'factor_time_s': with_settings.meta['newton']['factor_time_s']}, name
    # all three off: the machine's BLAS thread count
    monkeypatch.setattr(solve_module, '_attempt', bare)
    without = solve(problem())
    assert np.abs(with_settings.u - without.u).max() <= 1e-9 * peak
    assert abs(with_settings.meta['newton']['iterations']
               - without.meta['newton']['iterations']) <= 1
