"""The errors jaxsearch raises for bad input, and the range check that names the field.

A leaf module (it imports no other part of jaxsearch, and JAX only when a value is checked), so
that every layer, the scenes and the command line included, can raise and catch the same errors.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "CameraError",
    "ConfigError",
    "ExtraError",
    "SceneError",
    "SessionError",
    "check_range",
    "is_concrete",
    "require_extra",
]


class ConfigError(ValueError):
    """A configuration or parameter value is outside its allowed range."""


class SceneError(ValueError):
    """A scene that cannot be loaded or searched; the message names the file or the scene."""


class SessionError(RuntimeError):
    """A robot session log that cannot be read or continued; the message names the file."""


class CameraError(RuntimeError):
    """A camera or image source that cannot deliver a usable frame; names the source."""


class ExtraError(ImportError):
    """An optional extra (``jaxsearch[ros]``, ``jaxsearch[viz]``) that a feature needs is not
    installed; the message names the extra to install."""


def require_extra(module: str, extra: str):
    """``module`` imported, or ExtraError naming ``pip install 'jaxsearch[extra]'``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise ExtraError(
            f"{top} is not installed (needed here): pip install 'jaxsearch[{extra}]'"
        ) from exc


def is_concrete(value: Any) -> bool:
    """True for host numbers / arrays whose value can be checked (not tracers, not sentinels)."""
    import jax

    if isinstance(value, jax.core.Tracer):
        return False
    return isinstance(value, (bool, int, float, np.ndarray, np.generic, jax.Array))


def check_range(
    owner: str,
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise ConfigError naming ``owner.name`` unless every element of ``value`` is finite and
    lies in the interval [lo, hi] (open at an end with ``lo_open`` / ``hi_open``); traced values
    are not checked."""
    if not is_concrete(value):
        return
    arr = np.asarray(value, dtype=np.float64)
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    interval = f"{left}{lo}, {hi}{right}"
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{owner}.{name} = {value!r} must be finite; allowed range {interval}")
    bad_lo = np.any(arr <= lo) if lo_open else np.any(arr < lo)
    bad_hi = np.any(arr >= hi) if hi_open else np.any(arr > hi)
    if bad_lo or bad_hi:
        raise ConfigError(f"{owner}.{name} = {value!r} is out of range; allowed {interval}")
