"""The process settings a solve runs under: memory and BLAS threads (README "Memory").

Each is a context manager that is restored on exit. The memory settings change no
number the solver computes; the BLAS thread count changes only round-off, where
OpenBLAS's threaded kernels split a sum differently (an AMD EPYC with its Haswell
kernels: u_ffw 1.1e-10 of its peak).

A Newton solve of the ANCF arm allocates and frees the same large arrays at every
factorisation (N = 10: the scattered Jacobian, ~40 MB of condensing blocks, the
factor). By default glibc serves every block above 128 KiB with a fresh mmap and
returns it with munmap on free, and numpy asks for transparent huge pages on blocks
of 4 MiB and more, so each factorisation faults the same memory in again, page by
page (on this machine, a virtual machine, a page fault is expensive).

* ``keep_freed_memory``: glibc keeps the freed blocks in its heap while the solve
  runs and hands them to the next allocation, already mapped; at the end the free
  memory goes back to the kernel (``malloc_trim``).
* ``no_huge_pages``: numpy does not madvise huge pages; with THP ``defrag = madvise``
  (a common default) the first factorisation of a process waited in direct
  compaction (N = 10, first factor 0.58-0.82 s against 0.44-0.46 s without).
* ``single_blas_thread``: OpenBLAS runs single-threaded while a solve runs (process-
  wide: so are the wheels' OpenBLAS thread counts). The dense blocks of a solve are
  small; OpenBLAS's thread hand-offs made a factorisation 5x slower on busy cores,
  and the 124 x 124 zero-dynamics eig of N = 10 took 0.1-0.2 s instead of 0.01 s in
  every other solve.

Where the C library is not glibc, numpy lacks its flag or no OpenBLAS is loaded, the
context does nothing.
"""
from __future__ import annotations

import contextlib
import ctypes
import threading

#: glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: glibc's initial M_TRIM_THRESHOLD and M_MMAP_THRESHOLD (128 KiB), restored on exit
GLIBC_DEFAULT_THRESHOLD = 128 * 1024
#: inside ``keep_freed_memory``: blocks up to this size come from the heap, and up to
#: this much free memory stays at its top
HEAP_THRESHOLD = 1 << 30


def _glibc():
    """(mallopt, malloc_trim) of the process's C library, or None where it is not glibc."""
    try:
        libc = ctypes.CDLL(None)        # TypeError on Windows, no mallopt on macOS/musl
        mallopt, trim = libc.mallopt, libc.malloc_trim
    except (OSError, AttributeError, TypeError):
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return mallopt, trim


class _ProcessSetting:
    """A process-wide setting held while any solve runs, in any thread: reentrant
    under a lock. Every enter calls ``_apply(first)`` (first: no solve holds it yet),
    and what the first one returns is handed to ``_restore`` at the last exit."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._depth, cls._saved, cls._lock = 0, None, threading.Lock()

    def _apply(self, first: bool):
        raise NotImplementedError

    def _restore(self, saved) -> None:
        raise NotImplementedError

    def __enter__(self):
        cls = type(self)
        with cls._lock:
            saved = self._apply(cls._depth == 0)
            if cls._depth == 0:
                cls._saved = saved
            cls._depth += 1
        return self

    def __exit__(self, *exc):
        cls = type(self)
        with cls._lock:
            cls._depth -= 1
            if cls._depth == 0:
                self._restore(cls._saved)
                cls._saved = None
        return False


class keep_freed_memory(_ProcessSetting, contextlib.ContextDecorator):
    """Context (and decorator): freed blocks stay in glibc's heap for reuse while the
    solve runs.

    Process-wide and reentrant (nested solves, solves in several threads: the
    outermost exit restores). On exit M_MMAP_THRESHOLD and M_TRIM_THRESHOLD go back
    to glibc's initial 128 KiB (glibc has no getter; an explicit value also ends its
    dynamic threshold, which only ever raises it from there) and ``malloc_trim(0)``
    returns the free memory, so the process does not keep its peak.
    """

    _lib = False            # not looked up yet

    def _recreate_cm(self):
        return type(self)()     # as a decorator: a fresh instance per call

    @classmethod
    def _glibc(cls):
        if cls._lib is False:
            cls._lib = _glibc()
        return cls._lib

    def _apply(self, first):
        lib = self._glibc()
        if first and lib is not None:
            mallopt, _ = lib
            mallopt(_M_MMAP_THRESHOLD, HEAP_THRESHOLD)
            mallopt(_M_TRIM_THRESHOLD, HEAP_THRESHOLD)

    def _restore(self, saved):
        lib = self._glibc()
        if lib is not None:
            mallopt, trim = lib
            mallopt(_M_MMAP_THRESHOLD, GLIBC_DEFAULT_THRESHOLD)
            mallopt(_M_TRIM_THRESHOLD, GLIBC_DEFAULT_THRESHOLD)
            trim(0)


class no_huge_pages(contextlib.ContextDecorator):
    """Context (and decorator): numpy does not ask for transparent huge pages for the
    arrays made inside.

    Where the kernel defragments on a huge-page fault (THP ``defrag = madvise``, a common
    default), the first factorisation of a process waited in direct compaction: ANCF
    N = 10, first factor 0.58-0.82 s against 0.44-0.46 s without (the later ones equal,
    0.29-0.44 s either way: streamed once, the blocks gain nothing from huge pages).
    A process-wide numpy flag, restored on exit; where numpy lacks it this does nothing.
    """

    def _recreate_cm(self):
        return type(self)()     # as a decorator: a fresh instance per call (it keeps _prev)

    def __enter__(self):
        try:
            from numpy._core.multiarray import _set_madvise_hugepage
        except ImportError:
            _set_madvise_hugepage = None
        self._set = _set_madvise_hugepage
        self._prev = self._set(False) if self._set is not None else None
        return self

    def __exit__(self, *exc):
        if self._set is not None:
            self._set(self._prev)
        return False


class single_blas_thread(_ProcessSetting, contextlib.ContextDecorator):
    """Context (and decorator): OpenBLAS single-threaded while any solve runs, the
    previous thread counts restored when the last one ends.

    The blocks of a solve are small (nx <= a few hundred) and the staircase is a chain
    of K short LAPACK calls: threads buy nothing. With every core busy (ROS nodes
    beside the solver) OpenBLAS's thread hand-offs made one factorisation 5x slower;
    with the second core idle, the N = 10 zero-dynamics eig (124 x 124) took 0.1-0.2 s
    instead of 0.01 s in every other solve (the hand-off waits for the idle core).

    ``openblas_set_num_threads_local`` is process-wide in the OpenBLAS builds of the
    numpy and scipy wheels (a count set in one thread is the count in all), so the
    context is too: reentrant across threads, like ``keep_freed_memory``; the
    outermost exit restores (otherwise a worker that exits last would restore the 1
    its sibling set). Every OpenBLAS copy loaded in the process (numpy's and scipy's)
    is set; where none is found this does nothing.
    """

    _setters = None

    def _recreate_cm(self):
        return type(self)()     # as a decorator: a fresh instance per call

    @classmethod
    def _find(cls):
        if cls._setters is None:
            import numpy  # noqa: F401 - both OpenBLAS copies loaded before the scan
            import scipy.linalg  # noqa: F401
            setters = []
            try:
                with open('/proc/self/maps') as f:
                    paths = sorted({line.split()[-1] for line in f
                                    if 'openblas' in line and '.so' in line.split()[-1]})
                for path in paths:
                    fn = getattr(ctypes.CDLL(path), 'openblas_set_num_threads_local', None)
                    if fn is not None:
                        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
                        setters.append(fn)
            except OSError:
                setters = []
            cls._setters = setters
        return cls._setters

    def _apply(self, first):
        # every enter sets 1 (in a build where the count is per thread, that is this
        # thread's); the first enter's previous counts are restored at the last exit
        return [(fn, fn(1)) for fn in self._find()]

    def _restore(self, saved):
        for fn, prev in saved:
            fn(prev)
