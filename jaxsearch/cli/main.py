"""The ``jaxsearch`` command's entry point: parse, turn on the compilation cache, run, and
turn bad input into a one-line error (exit 2)."""

from __future__ import annotations

import os
import sys

from jaxsearch.cli.parser import build_parser
from jaxsearch.errors import CameraError, ConfigError, ExtraError, SessionError

__all__ = ["build_parser", "main"]


def use_caches() -> str | None:
    """Turn on the user's caches under :func:`jaxsearch.disk_cache.cache_root`
    (``$XDG_CACHE_HOME/jaxsearch``, default ``~/.cache/jaxsearch``): JAX's persistent
    compilation cache in ``jit/`` (a second run loads its programs instead of compiling them;
    a ``JAX_COMPILATION_CACHE_DIR`` already set is kept) and the array cache in ``arrays/``
    (the scenes' line-of-sight tables).  ``JAXSEARCH_NO_CACHE=1`` turns both off.  Returns the
    compilation cache's folder, or None."""
    from jaxsearch import disk_cache

    root = disk_cache.cache_root()
    if root is None:
        return None
    folder = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(root / "jit")
    import jax

    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None  # an unwritable home: run without the caches
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    disk_cache.enable(root)
    return folder


def main(argv: list[str] | None = None) -> int:
    """Run the command of ``argv`` (default the process's); 2 with a one-line error for bad
    input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "size", None) is not None:
        args.width, args.height = args.size
    from jaxsearch import disk_cache

    before = disk_cache.enabled_folder()  # a caller's own setting comes back after the command
    use_caches()
    try:
        return args.func(args)
    except (ConfigError, ValueError, OSError, SessionError, CameraError, ExtraError) as exc:
        # OSError: a full disk, a folder that vanished; finished chunks stay for --resume
        print(f"jaxsearch: error: {exc}", file=sys.stderr)
        return 2
    finally:
        disk_cache.disable() if before is None else disk_cache.enable(before)
