"""The one Result type that travels everywhere, and its ``.npz`` form (CLI contract).

Keys of the ``.npz`` (same for every model):
    t    (K,)      time grid [s], from T0 to Tf
    u    (K, m)    input u_ffw (torque [N m] or velocity [rad/s], see meta.input_kind)
    q    (K, n)    coordinates (two-link: [alpha, beta] in rad; ANCF: nodal coordinates e)
    v    (K, n)    velocities
    z    (K, m)    output computed from q [rad]
    z_d  (K, m)    desired output [rad]
    meta ()        JSON string: model, parameters, solver statistics
Any further arrays (``extras``: e.g. actuator effort, beam shapes) are stored under
their own names.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ParameterError

CORE_KEYS = ('t', 'u', 'q', 'v', 'z', 'z_d')


def output_error(z, z_d):
    """z - z_d [rad], wrapped to [-pi, pi) where it left [-pi, pi]: the outputs are
    angles (the ANCF tip angle and the two-link output are atan2 values in (-pi, pi],
    z_d may reach +-pi), so a motion to 180 deg read 360 deg of error where the
    measured angle had wrapped."""
    d = np.asarray(z, dtype=float) - np.asarray(z_d, dtype=float)
    # only where it wrapped: elsewhere the difference keeps its bits
    return np.where(np.abs(d) > np.pi, (d + np.pi) % (2.0 * np.pi) - np.pi, d)


def as_path(path, what: str = 'path') -> Path:
    """``path`` (a str or os.PathLike with a file name) as a Path; ParameterError naming
    ``what`` otherwise (None was pathlib's TypeError, '' a ValueError about '.')."""
    if not isinstance(path, (str, os.PathLike)) or not str(path) or not Path(path).name:
        raise ParameterError(f'{what} must be a file path (str or Path), got {path!r}')
    return Path(path)


def npz_path(path) -> Path:
    """``path`` with ``.npz`` appended where it has another suffix (numpy's savez does
    so itself: this is the name of the file it writes)."""
    path = as_path(path, 'the result file')
    return path if path.suffix == '.npz' else path.with_name(path.name + '.npz')


def _umask() -> int:
    """The process's umask, read without setting it (os.umask sets it, for every thread)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('Umask:'):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


@contextlib.contextmanager
def atomic_write(path: Path, mode: int | None = None):
    """A binary file whose content becomes ``path`` only when the block ends without an
    error: written to a temporary file beside it and renamed over ``path`` at the end;
    on any error the temporary file goes and ``path`` stays as it was (a full disk left
    a broken file). ``mode``: its permissions (default 0666 less the umask, as open()
    makes them; mkstemp makes 0600). Raises OSError."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.partial', dir=path.parent)
    try:
        with os.fdopen(fd, 'wb') as f:
            yield f
        os.chmod(tmp, 0o666 & ~_umask() if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _nearest_folder(path: Path) -> Path:
    """``path`` itself or its nearest ancestor that exists."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _can_create_in(folder: Path) -> bool:
    """Whether a file can be created in ``folder``: tried, not asked (``os.access`` says
    yes to root for /proc and for read-only mounts)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def check_writable(path, name: str = '--out') -> Path:
    """The ``.npz`` path a result will be written to (``npz_path``), checked before the
    work that makes it: ParameterError naming ``name`` where it is a folder or its
    folder cannot be made or written."""
    for p in (Path(path), npz_path(path)):
        if p.is_dir():
            raise ParameterError(f'{name} {str(p)!r} is a folder, give a file name')
    path = npz_path(path)
    parent = _nearest_folder(path.parent)
    if not parent.is_dir() or not _can_create_in(parent):
        raise ParameterError(f'{name} {str(path)!r} cannot be written ({str(parent)!r} is '
                             'not a writable folder)')
    return path


def check_not_input(out: Path, name: str, inputs: dict) -> None:
    """ParameterError where the output ``out`` (flag ``name``) is one of the input files
    {flag: path or None}: the input would be overwritten by the result."""
    for flag, inp in inputs.items():
        if inp and Path(inp).is_file() and out.exists() and os.path.samefile(inp, out):
            raise ParameterError(f'{name} {str(out)!r} is the input file of {flag}: give '
                                 'another name (it would be overwritten)')


def check_folder_writable(path, name: str = '--plot') -> Path:
    """A folder figures will be written into, checked before the work: ParameterError
    naming ``name`` where it is a file, or it (or the folder it would be made in) cannot
    be written. Nothing is created."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(f'{name} {str(path)!r} is a file, give a folder')
    near = _nearest_folder(path)
    if not near.is_dir() or not _can_create_in(near):
        raise ParameterError(f'{name} {str(path)!r} cannot be written ({str(near)!r} is not '
                             'a writable folder)')
    return path


def jsonable(obj):
    """Convert numpy scalars/arrays inside ``obj`` for json.dumps."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else (1e308 if obj > 0 else -1e308)
    return obj


@dataclass
class Result:
    """A trajectory on a time grid: solver output or simulation output."""

    t: np.ndarray
    u: np.ndarray
    q: np.ndarray
    v: np.ndarray
    z: np.ndarray
    z_d: np.ndarray
    meta: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        for k in CORE_KEYS:
            try:
                if np.iscomplexobj(getattr(self, k)):   # numpy would drop the imaginary part
                    raise TypeError
                a = np.asarray(getattr(self, k), dtype=float)
            except (TypeError, ValueError):
                raise ParameterError(f'Result.{k} must be an array of real numbers') from None
            setattr(self, k, a[:, None] if k != 't' and a.ndim == 1 else a)
        if self.t.ndim != 1:
            raise ParameterError(f'Result.t must have shape (K,), got {self.t.shape}')
        with np.errstate(invalid='ignore'):     # inf - inf: not a decrease
            down = np.diff(self.t) < 0.0
        if np.any(down):
            k = int(np.argmax(down)) + 1
            raise ParameterError(f'Result.t must not decrease: t[{k}] = {self.t[k]:g} s < '
                                 f't[{k - 1}] = {self.t[k - 1]:g} s')
        if not isinstance(self.meta, dict) or not isinstance(self.extras, dict):
            raise ParameterError('Result.meta and Result.extras must be dicts')
        K = self.t.shape[0]
        for k in CORE_KEYS[1:]:
            a = getattr(self, k)
            if a.ndim != 2 or a.shape[0] != K:
                raise ParameterError(f'Result.{k} has shape {a.shape}, it needs (K, ...) with '
                                     f'K = {K} rows as t')

    @property
    def tracking_error(self) -> np.ndarray:
        """z - z_d, shape (K, m) [rad], wrapped (``output_error``)."""
        return output_error(self.z, self.z_d)

    def save_npz(self, path) -> Path:
        """Write the ``.npz`` contract to ``path`` (``.npz`` appended where it has another
        suffix, as numpy does: the path returned is the file written); ParameterError
        where it cannot be written. Written to a temporary file beside it and renamed at
        the end: a failed write (a full disk) leaves no broken file, and an old one as it
        was."""
        path = npz_path(path)
        arrays = {k: getattr(self, k) for k in CORE_KEYS}
        for k in CORE_KEYS:      # load_npz refuses such a file: none is written
            if not np.all(np.isfinite(arrays[k])):
                raise ParameterError(f'Result.{k} holds non-finite values: a result with '
                                     'NaN or inf is not written')
        for k, val in self.extras.items():
            if not isinstance(k, str) or not k:
                raise ParameterError(f'extra array names must be non-empty strings, got {k!r}')
            if k in arrays or k == 'meta':
                raise ParameterError(f'extra array name {k!r} collides with a core key')
            a = np.asarray(val)
            if a.dtype.kind not in 'biufcSU':
                # an object array is written pickled, and load_npz reads no pickles
                raise ParameterError(f'extra {k!r} must be an array of numbers or strings, '
                                     f'got {type(val).__name__} ({a.dtype})')
            arrays[k] = a
        try:
            arrays['meta'] = np.array(json.dumps(jsonable(self.meta)))
        except (TypeError, ValueError) as exc:
            raise ParameterError(f'Result.meta must be JSON-serialisable: {exc}') from None
        if path.exists() and not path.is_file():
            raise ParameterError(f'cannot write {str(path)!r}: it exists and is not a file')
        try:
            with atomic_write(path) as f:
                np.savez_compressed(f, **arrays)
        except OSError as exc:
            raise ParameterError(f'cannot write {str(path)!r}: {exc.strerror or exc}') from None
        return path

    @classmethod
    def load_npz(cls, path) -> 'Result':
        """Read a result written by ``save_npz``; clear error for a bad file."""
        path = as_path(path, 'the result file')
        if path.is_dir():
            raise ParameterError(f'input file {str(path)!r} is a directory, not a .npz result')
        if not path.is_file():
            raise ParameterError(f'input file {str(path)!r} does not exist')
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):     # a .npy file: one array
                raise ParameterError(f'{path}: not a .npz result (a single array, as '
                                     '.npy holds)')
            with data:
                missing = [k for k in CORE_KEYS if k not in data.files]
                if missing:
                    raise ParameterError(f'{path}: not a stableinv result, missing keys {missing}')
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            if isinstance(exc, ParameterError):
                raise
            # numpy's own text for a file that is no .npz advises allow_pickle=True:
            # not advice for a results file
            why = ('not a .npz archive' if 'allow_pickle' in str(exc) or
                   isinstance(exc, (EOFError, zipfile.BadZipFile)) else str(exc))
            raise ParameterError(f'{path}: cannot read as .npz ({why})') from None
        try:
            meta = json.loads(str(arrays.pop('meta'))) if 'meta' in arrays else {}
        except ValueError:
            raise ParameterError(f"{path}: its 'meta' is not the JSON a result holds") from None
        if not isinstance(meta, dict):
            raise ParameterError(f"{path}: its 'meta' is not the JSON a result holds")
        core = {k: arrays.pop(k) for k in CORE_KEYS}
        for k in CORE_KEYS:
            if core[k].dtype.kind not in 'fiu':
                raise ParameterError(f'{path}: array {k!r} holds {core[k].dtype} values, not '
                                     'real numbers')
        for k in CORE_KEYS:
            if not np.all(np.isfinite(core[k])):
                raise ParameterError(f'{path}: array {k!r} holds non-finite values')
        return cls(**core, meta=meta, extras=arrays)
