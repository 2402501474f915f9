"""A content-addressed disk cache for arrays that are slow to compute and pure in their inputs.

The ``jaxsearch`` command turns it on (with JAX's persistent compilation cache) in the user's
cache folder, ``$XDG_CACHE_HOME/jaxsearch`` (default ``~/.cache/jaxsearch``);
``JAXSEARCH_NO_CACHE=1`` turns both off.  Library code calls :func:`cached` around a pure
computation; with the cache off (the default for Python callers until :func:`enable`) it just
computes.

An entry's key is a SHA-256 of everything its value depends on: the caller's inputs (array
bytes, shapes and dtypes, scalars), the package's files (its code, data and scenes, so an
edited checkout never reads an entry of other code), the JAX version and the backend.  A hit
therefore returns exactly the array the computation would (a test checks it); an entry that
cannot be read (torn, foreign) is recomputed and rewritten, and a cache folder that cannot be
written is skipped.  Entries are written atomically (a temporary file, then a rename).
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = [
    "cache_root",
    "cached",
    "cached_arrays",
    "disable",
    "enable",
    "enabled_folder",
    "entry_path",
    "key_of",
    "source_digest",
    "store",
]

_STATE = {"folder": None}


def cache_root() -> Path | None:
    """The user's jaxsearch cache folder (``$XDG_CACHE_HOME/jaxsearch``, default
    ``~/.cache/jaxsearch``), or None when ``JAXSEARCH_NO_CACHE=1``."""
    if os.environ.get("JAXSEARCH_NO_CACHE") == "1":
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxsearch"


def enable(folder: str | os.PathLike) -> None:
    """Keep computed arrays under ``folder`` (created when needed)."""
    _STATE["folder"] = Path(folder)


def disable() -> None:
    """Compute every time (the default)."""
    _STATE["folder"] = None


def enabled_folder() -> Path | None:
    """The folder arrays are kept in, or None when the cache is off."""
    return _STATE["folder"]


@functools.cache
def source_digest() -> str:
    """SHA-256 of the package as installed: every file under ``jaxsearch/`` (the code, the
    shipped data and scenes; compiled bytecode aside), by relative path and content."""
    root = Path(__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            h.update(str(path.relative_to(root)).encode() + b"\0")
            h.update(path.read_bytes())
    return h.hexdigest()


def _feed(h, value) -> None:
    """Hash ``value`` (an array, a scalar, a string, or a tuple/list of them) unambiguously."""
    if isinstance(value, (tuple, list)):
        h.update(f"seq{len(value)}(".encode())
        for v in value:
            _feed(h, v)
        h.update(b")")
    elif isinstance(value, (str, bool, int, float)) or value is None:
        h.update(f"{type(value).__name__}:{value!r};".encode())
    else:
        a = np.ascontiguousarray(np.asarray(value))
        h.update(f"array{a.dtype.str}{a.shape};".encode())
        h.update(a.tobytes())


def key_of(name: str, inputs) -> str:
    """The entry name of computation ``name`` on ``inputs`` (see the module docstring)."""
    import jax

    h = hashlib.sha256()
    _feed(h, (name, source_digest(), jax.__version__, jax.default_backend(), inputs))
    return f"{name}-{h.hexdigest()[:32]}"


def cached(name: str, inputs, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """``compute()`` (a NumPy array), or the array an earlier call with the same ``name`` and
    ``inputs`` stored, when the cache is on (:func:`enable`).  ``inputs`` must hold everything
    ``compute`` depends on besides the package's code."""
    return cached_arrays(name, inputs, lambda: {"value": compute()})["value"]


def cached_arrays(
    name: str, inputs, compute: Callable[[], dict[str, np.ndarray]]
) -> dict[str, np.ndarray]:
    """:func:`cached` for a computation that gives several named arrays (one ``.npz`` entry)."""
    path = entry_path("arrays", key_of(name, inputs), ".npz")
    if path is None:
        return {k: np.asarray(v) for k, v in compute().items()}
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        pass  # no entry yet, or one that cannot be read (torn, foreign): compute it again
    value = {k: np.asarray(v) for k, v in compute().items()}
    store(path, lambda f: np.savez(f, **value))
    return value


def entry_path(kind: str, key: str, suffix: str) -> Path | None:
    """Where the entry ``key`` of ``kind`` ("arrays", "programs") lives, or None when the
    cache is off."""
    folder = _STATE["folder"]
    return None if folder is None else Path(folder) / kind / f"{key}{suffix}"


def store(path: Path, write: Callable) -> bool:
    """Write an entry atomically: ``write(file)`` into a temporary file beside ``path``, then
    a rename.  False (and nothing left behind) when the folder cannot be written or the disk
    is full: the caller's value is still right, only not kept."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    except OSError:
        return False
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
        return True
    except OSError:
        Path(tmp).unlink(missing_ok=True)
        return False
