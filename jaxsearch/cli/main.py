"""The ``jaxsearch`` command's entry point: parse, turn on the compilation cache, run, and
turn bad input into a one-line error (exit 2)."""

from __future__ import annotations

import os
import sys

from jaxsearch.cli.parser import build_parser
from jaxsearch.errors import CameraError, ConfigError, SessionError

__all__ = ["build_parser", "main"]


def use_compilation_cache() -> str | None:
    """Point JAX's persistent compilation cache at the user's cache folder
    (``$XDG_CACHE_HOME/jaxsearch/jit``, default ``~/.cache/jaxsearch/jit``), so that a second run
    loads its programs instead of compiling them.  ``JAXSEARCH_NO_CACHE=1`` turns it off; a
    ``JAX_COMPILATION_CACHE_DIR`` already set is kept.  Returns the folder, or None."""
    if os.environ.get("JAXSEARCH_NO_CACHE") == "1":
        return None
    folder = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if not folder:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = os.path.join(base, "jaxsearch", "jit")
    import jax

    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None  # an unwritable home: run without the cache
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder


def main(argv: list[str] | None = None) -> int:
    """Run the command of ``argv`` (default the process's); 2 with a one-line error for bad
    input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "size", None) is not None:
        args.width, args.height = args.size
    use_compilation_cache()
    try:
        return args.func(args)
    except (ConfigError, ValueError, OSError, SessionError, CameraError) as exc:
        # OSError: a full disk, a folder that vanished; finished chunks stay for --resume
        print(f"jaxsearch: error: {exc}", file=sys.stderr)
        return 2
