"""The process settings a solve runs under (``inversion/runtime.py``): what they switch,
that they are restored, and that they change no number.

glibc's mallinfo2 counts the blocks served by mmap (``hblks``): a large block comes
from a fresh mapping by default and from the heap inside ``keep_freed_memory``.
OpenBLAS's ``openblas_set_num_threads_local`` returns the count it replaces, which
shows the count in force.
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from stableinv_ros.inversion import runtime
from stableinv_ros.inversion.solve import Problem, solve
from stableinv_ros.models.ancf.manipulator import AncfManipulator
from stableinv_ros.trajectories import RestToRest


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ('arena', 'ordblks', 'smblks', 'hblks', 'hblkhd', 'usmblks', 'fsmblks',
                 'uordblks', 'fordblks', 'keepcost')]


def _mallinfo2():
    try:
        fn = ctypes.CDLL(None).mallinfo2
    except AttributeError:
        pytest.skip('not glibc >= 2.33 (no mallinfo2)')
    fn.restype = _Mallinfo2
    return fn


def _mapped_blocks_while_holding(nbytes: int) -> int:
    """How many more mmap-served blocks there are while an nbytes array is alive."""
    info = _mallinfo2()
    before = info().hblks
    a = np.ones(nbytes // 8)
    during = info().hblks
    del a
    return int(during - before)


def test_keep_freed_memory_serves_large_blocks_from_the_heap_and_restores():
    big = 8 << 20        # 8 MiB: above glibc's 128 KiB and its 32 MiB dynamic ceiling
    assert _mapped_blocks_while_holding(64 << 20) == 1       # default: a fresh mapping
    with runtime.keep_freed_memory():
        assert _mapped_blocks_while_holding(big) == 0        # from the heap
        with runtime.keep_freed_memory():                 # nested: still on
            assert _mapped_blocks_while_holding(big) == 0
        assert _mapped_blocks_while_holding(big) == 0        # the inner exit keeps it
    assert _mapped_blocks_while_holding(big) == 1            # restored
    assert runtime.keep_freed_memory._depth == 0


def test_keep_freed_memory_returns_the_free_memory_on_exit():
    info = _mallinfo2()
    with runtime.keep_freed_memory():
        blocks = [np.ones((32 << 20) // 8) for _ in range(4)]   # 128 MiB in the heap
        del blocks
        assert info().fordblks >= 100 << 20                  # kept free for reuse
    assert info().fordblks < 100 << 20                       # trimmed at the exit


def test_no_huge_pages_restores_numpys_setting():
    from numpy._core.multiarray import _set_madvise_hugepage
    before = _set_madvise_hugepage(True)
    try:
        with runtime.no_huge_pages():
            assert _set_madvise_hugepage(False) is False      # off inside
        assert _set_madvise_hugepage(True) is True            # restored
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


def test_the_runtime_settings_change_no_number(monkeypatch):
    """The same solve with the three settings switched off gives bitwise the same u_ffw."""
    from stableinv_ros.inversion import solve as solve_module

    problem = lambda: Problem(AncfManipulator(elements=2), RestToRest.from_degrees(0, 30, 1.0))
    with_settings = solve(problem())

    class off:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False
    monkeypatch.setattr(solve_module, 'keep_freed_memory', off)
    monkeypatch.setattr(solve_module, 'no_huge_pages', off)
    monkeypatch.setattr(solve_module, '_solve', solve_module._solve.__wrapped__)
    without = solve(problem())
    assert np.array_equal(with_settings.u, without.u)
    assert with_settings.meta['newton']['iterations'] == without.meta['newton']['iterations']
