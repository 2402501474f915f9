"""The ``jaxsearch`` command's parser and entry point."""

from __future__ import annotations

import argparse
import os
import sys

from jaxsearch.cli.commands import cmd_merge, cmd_render, cmd_table1
from jaxsearch.cli.flags import add_model_args, flag_default, model_flag
from jaxsearch.cli.run import cmd_run
from jaxsearch.config import DEFAULT_OPTIONS, SCORE_KERNELS, SCORE_PRECISIONS, ConfigError
from jaxsearch.policies import GREEDY, POLICIES
from jaxsearch.robot.cli import add_parser as add_robot_parser
from jaxsearch.robot.session import SessionError
from jaxsearch.robot.sources import CameraError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxsearch`` parser: run, table1, merge, render, robot."""
    parser = argparse.ArgumentParser(
        prog="jaxsearch",
        description="Batch simulator for active visual search (Rasouli & Tsotsos; Ye & Tsotsos).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_run, _add_table1, _add_merge, _add_render, add_robot_parser):
        add(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser(
        "run",
        help="run a Monte Carlo batch of search episodes",
        description="Run randomized search episodes and write one row per episode.",
    )
    run.add_argument(
        "--scene",
        default="office",
        help="room | office | floor | random:SEED[:WxD] | office1..3 | FILE.xml (default office)",
    )
    run.add_argument("--episodes", type=int, default=256, help="number of episodes (default 256)")
    run.add_argument(
        "--seed", type=int, default=0, help="base seed (episode i uses fold_in(seed, i))"
    )
    run.add_argument("--out", default="results/run.parquet", help="output .parquet or .csv")
    run.add_argument(
        "--chunk",
        type=int,
        default=DEFAULT_OPTIONS.slots,
        help="episodes per device call / checkpoint (ExecOptions.slots); 0: as many as fit in "
        f"half the device memory (default {DEFAULT_OPTIONS.slots})",
    )
    run.add_argument("--resume", action="store_true", help="continue an interrupted run")
    par = run.add_argument_group("devices and processes (jaxsearch.parallel)")
    par.add_argument(
        "--devices", type=int, default=None, help="local devices to split episodes over (all)"
    )
    par.add_argument("--coordinator", default=None, help="host:port of process 0 (multi-process)")
    par.add_argument(
        "--coordinator-timeout",
        type=int,
        default=120,
        help="seconds to wait for every process at the coordinator (default 120)",
    )
    par.add_argument("--num-processes", type=int, default=None)
    par.add_argument("--process-id", type=int, default=None)
    speed = run.add_argument_group("scoring (speed; the same decisions up to rounding)")
    speed.add_argument(
        "--score-precision",
        choices=("auto",) + SCORE_PRECISIONS,
        default="auto",
        help="the scoring products: float32 ('highest') or a GPU tensor-core split; auto "
        "(default): bf16x3 with the Pallas kernel, float32 otherwise",
    )
    speed.add_argument(
        "--score-kernel",
        choices=("auto",) + SCORE_KERNELS,
        default="auto",
        help="XLA or the Pallas kernel (GPU only); auto (default): the Pallas kernel on a GPU "
        "(the fastest), XLA elsewhere",
    )
    run.add_argument(
        "--policy",
        choices=tuple(POLICIES),
        default=GREEDY.name,
        help=f"where to look or move next (default {GREEDY.name}: the paper's)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--mode",
        choices=("abstract", "rendered"),
        default="abstract",
        help="abstract: detection drawn from b (fast); rendered: each look renders a frame and "
        "the pixel recognizer decides, with b calibrated to it (--d-min/--d-max/--facing-deg "
        "do not apply)",
    )
    add_model_args(run)
    run.set_defaults(func=cmd_run)


def _add_table1(sub) -> None:
    t1 = sub.add_parser(
        "table1",
        help="the paper's Table I: paired rendered searches without and with attention",
        description="Paired Monte Carlo reproduction of Table I in the built-in offices; "
        "writes episodes.parquet, summary.json, table1.md and PNG plots into --out.",
    )
    t1.add_argument("--episodes", type=int, default=12, help="placements per scene (default 12)")
    t1.add_argument("--out", default="results/table1-quick", help="output folder")
    t1.add_argument(
        "--scenes", nargs="+", default=["office1", "office2", "office3"], help="MJCF scenes"
    )
    t1.add_argument("--seed", type=int, default=0)
    t1.add_argument("--chunk", type=int, default=64, help="placements per chunk / checkpoint")
    for flag in ("--max-actions", "--kappa", "--theta-move", "--position-spacing"):
        f = model_flag(flag)
        default = flag_default(f)
        t1.add_argument(flag, type=type(default), default=default, help=f"{f.help} ({default})")
    t1.add_argument("--resume", action="store_true", help="continue an interrupted run")
    t1.add_argument("--quiet", action="store_true", help="no progress bar")
    t1.set_defaults(func=cmd_table1)


def _add_merge(sub) -> None:
    mrg = sub.add_parser(
        "merge",
        help="join the per-process result files of a multi-process run",
        description="Join *.part-K-of-N files of jaxsearch run (one per process) in episode order.",
    )
    mrg.add_argument("parts", nargs="+", help="part files (.parquet or .csv)")
    mrg.add_argument("--out", required=True, help="merged .parquet or .csv")
    mrg.set_defaults(func=cmd_merge)


def _add_render(sub) -> None:
    ren = sub.add_parser(
        "render",
        help="render one RGB-D frame from the robot camera to PNG",
        description="Render the robot camera's view; writes OUT (colour) and OUT_depth (depth).",
    )
    ren.add_argument("--scene", default="office1", help="scene name or MJCF path (default office1)")
    ren.add_argument(
        "--pose", type=float, nargs=3, metavar=("X", "Y", "YAW"), help="base pose: m, m, deg"
    )
    ren.add_argument("--pan", type=float, default=0.0, help="pan (deg)")
    ren.add_argument("--tilt", type=float, default=0.0, help="tilt (deg)")
    ren.add_argument("--size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"))
    ren.add_argument("--out", default="frame.png", help="colour PNG; depth goes to *_depth.png")
    ren.set_defaults(func=cmd_render)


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
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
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
