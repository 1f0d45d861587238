"""Cache of solver Results keyed by the hash of the parameter values (no rclpy).

Memory first, then ``<cache_dir>/<key>.npz`` (default ``~/.cache/stableinv_ros``,
or ``$XDG_CACHE_HOME/stableinv_ros``). The key is the SHA-256 of the canonical JSON
of the problem parameters, a format version and a hash of the solver's source
(``inversion/``, ``models/``, ``trajectories.py``, ``params.py``, ``results.py``), so
a changed value or a changed solver gives a new entry. A damaged cache file is
ignored (and replaced on the next solve).
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import threading
from pathlib import Path

from ..errors import StableInvError
from ..results import Result

CACHE_VERSION = 1


def default_cache_dir() -> Path:
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'stableinv_ros'


_PKG = Path(__file__).resolve().parent.parent
_SOURCES = ('inversion', 'models', 'trajectories.py', 'params.py', 'results.py')


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 over the solver's Python sources (sorted by path)."""
    h = hashlib.sha256()
    files = []
    for name in _SOURCES:
        p = _PKG / name
        files += sorted(p.rglob('*.py')) if p.is_dir() else [p]
    for f in files:
        if f.is_file():
            h.update(str(f.relative_to(_PKG)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(values: dict) -> str:
    text = json.dumps({'version': CACHE_VERSION, 'code': code_hash(), 'params': values},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


class ResultCache:
    def __init__(self, directory=None):
        self.directory = Path(directory) if directory else default_cache_dir()
        self._memory: dict[str, Result] = {}
        self._lock = threading.Lock()

    def path(self, values: dict) -> Path:
        return self.directory / f'{cache_key(values)}.npz'

    def get(self, values: dict):
        key = cache_key(values)
        with self._lock:
            if key in self._memory:
                return self._memory[key]
        path = self.path(values)
        if path.is_file():
            try:
                result = Result.load_npz(path)
            except (StableInvError, OSError, ValueError, KeyError):
                return None
            if result.meta.get('cache_key') != key:
                return None
            with self._lock:
                self._memory[key] = result
            return result
        return None

    def put(self, values: dict, result: Result):
        key = cache_key(values)
        result.meta['cache_key'] = key
        with self._lock:
            self._memory[key] = result
        try:     # save_npz writes atomically: a reader never sees half a file
            result.save_npz(self.path(values))
        except (OSError, StableInvError):
            pass  # a read-only cache directory (save_npz: ParameterError): memory only


def summary_line(result: Result, cached: bool = False) -> str:
    meta = result.meta
    newton = meta.get('newton') or {}
    res = newton.get('residual') or [float('nan')]
    model = meta.get('model')
    name = model.get('name') if isinstance(model, dict) else str(model)
    err = newton.get('error_estimate')
    text = (f'{name}: {newton.get("iterations", "?")} Newton iterations, residual '
            f'{res[-1]:.2e}' + (f', error estimate {err:.1e}' if err is not None else '')
            + f', solve {meta.get("solve_time_s", float("nan")):.3f} s, '
            f'dT = {meta.get("pre", float("nan")):.3f} s pre + '
            f'{meta.get("post", float("nan")):.3f} s post, {len(result.t)} samples')
    return text + (' (from cache)' if cached else '')
