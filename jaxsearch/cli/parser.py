"""The ``jaxsearch`` parser, built without importing JAX: ``jaxsearch --help`` and argument
errors answer at once.  A subcommand's function is imported when it runs
(:func:`jaxsearch.cli.arguments.command`); the flags' defaults and choices come from
:mod:`jaxsearch.cli.spec`; render, robot and view are in :mod:`jaxsearch.cli.edge_parser`."""

from __future__ import annotations

import argparse

from jaxsearch.cli.arguments import add_model_args, add_params_file, command, flag_dest
from jaxsearch.cli.edge_parser import add_render, add_robot, add_view
from jaxsearch.cli.spec import (
    AIM_BASES,
    DEFAULT_POLICY,
    DEFAULT_SLOTS,
    FRAME_EDGES,
    PLACEMENTS,
    POLICY_NAMES,
    PROJECTIONS,
    SALIENCY_RULES,
    SCORE_KERNELS,
    SCORE_PRECISIONS,
    SUPPORTS,
    model_flag,
)

__all__ = ["add_model_args", "build_parser", "flag_dest"]


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxsearch`` parser: run, tune, table1, table2, merge, render, robot, view."""
    parser = argparse.ArgumentParser(
        prog="jaxsearch",
        description="Batch simulator for active visual search (Rasouli & Tsotsos; Ye & Tsotsos).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    adders = (
        _add_run,
        _add_tune,
        _add_table1,
        _add_table2,
        _add_merge,
        add_render,
        add_robot,
        add_view,
    )
    for add in adders:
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
        default=DEFAULT_SLOTS,
        help="episodes per device call / checkpoint (ExecOptions.slots); 0: as many as fit in "
        f"half the device memory (default {DEFAULT_SLOTS})",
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
        choices=POLICY_NAMES,
        default=DEFAULT_POLICY,
        help=f"where to look or move next (default {DEFAULT_POLICY}: the paper's)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--expected",
        action="store_true",
        help="abstract mode: add each episode's exact chance of finding the target within the "
        "budget and its expected actions, time and distance given found (over all its "
        "detection draws; a second search per episode, to the budget)",
    )
    run.add_argument(
        "--mode",
        choices=("abstract", "rendered"),
        default="abstract",
        help="abstract: detection drawn from b (fast); rendered: each look renders a frame and "
        "the pixel recognizer decides, with b calibrated to it (--d-min/--d-max/--facing-deg "
        "do not apply)",
    )
    add_params_file(run)
    add_model_args(run)
    run.set_defaults(func=command("jaxsearch.cli.run", "cmd_run"))


TUNE_FIELDS = (
    "theta_move", "p_out", "model.b_max", "model.d_plateau_m", "model.sigma_d_m",
    "model.alpha_plateau_rad", "model.sigma_alpha_rad",
)  # fmt: skip
"""jaxsearch.tuning.TUNABLE's names (tested equal), for the parser without importing JAX."""


def _add_tune(sub) -> None:
    tune = sub.add_parser(
        "tune",
        help="tune planner parameters by gradient through relaxed searches, then judge them "
        "in the hard simulator on held-out placements",
        description="Maximize an objective of the relaxed expected outcome of training "
        "placements (abstract mode, known boundaries) over planner fields with an optax "
        "optimizer; then run the defaults and the tuned parameters on held-out placements "
        "of another seed, paired. Writes tune.json (every step; --resume continues it), "
        "params.json (the best step's, for jaxsearch run --params), evaluation.md / .json, "
        "curve.png and run.json into --out.",
    )
    tune.add_argument("--scene", default="room", help="as jaxsearch run (default room)")
    tune.add_argument("--episodes", type=int, default=64, help="training placements (64)")
    tune.add_argument("--seed", type=int, default=0, help="the training placements' seed (0)")
    tune.add_argument("--steps", type=int, default=30, help="optimizer steps (30)")
    tune.add_argument(
        "--fields",
        nargs="+",
        choices=TUNE_FIELDS,
        default=["theta_move", "model.b_max", "model.sigma_d_m"],
        metavar="FIELD",
        help=f"Params fields to tune, of: {', '.join(TUNE_FIELDS)} (default theta_move "
        "model.b_max model.sigma_d_m)",
    )
    tune.add_argument(
        "--objective",
        choices=("found", "time"),
        default="found",
        help="found (default): mean P(found within the budget); time: minus the mean "
        "expected search time",
    )
    tune.add_argument("--optimizer", default="adam", help="any optax optimizer (default adam)")
    tune.add_argument("--learning-rate", type=float, default=0.1, help="(0.1)")
    tune.add_argument("--temperature", type=float, default=0.5, help="the relaxed policy's (0.5)")
    tune.add_argument(
        "--relaxation",
        choices=("straight_through", "soft", "score_function"),
        default="straight_through",
        help="straight_through (default): the gradient of the weights' mixture along the "
        "hard search; soft: the mixture's search; score_function: decisions drawn from the "
        "weights, the gradient estimated by the score function (unbiased for the drawn "
        "policy). The recorded objective is the hard search's exact expected outcome, but "
        "with soft (the mixture's)",
    )
    tune.add_argument(
        "--evaluate",
        type=int,
        default=512,
        help="held-out placements for the hard-simulator comparison (512; 0: none)",
    )
    tune.add_argument("--eval-seed", type=int, default=None, help="their seed (--seed + 1)")
    tune.add_argument("--out", default="results/tune", help="output folder (results/tune)")
    tune.add_argument("--resume", action="store_true", help="continue an interrupted tuning")
    tune.add_argument("--quiet", action="store_true", help="no progress bar")
    add_params_file(tune)
    add_model_args(tune)
    tune.set_defaults(
        func=command("jaxsearch.cli.tune", "cmd_tune"),
        mode="abstract",
        chunk=DEFAULT_SLOTS,
        score_kernel="xla",
        score_precision="highest",
    )


def _add_scenes(p) -> None:
    """A paired study's ``--scenes``."""
    p.add_argument(
        "--scenes",
        nargs="+",
        default=["office1", "office2", "office3"],
        help="MJCF scenes, or a set of built-in ones: offices (office1-3) or paperlike "
        "(office4-9, 4 x 4 to 5 x 5 m)",
    )


def _add_study_flags(p, model_flags: tuple[str, ...]) -> None:
    """A paired study's --seed, --chunk, --resume, --quiet and model flags: the action budget,
    kappa, theta_move and ``model_flags``, each with the model's default."""
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=int, default=64, help="placements per chunk / checkpoint")
    for flag in ("--max-actions", "--kappa", "--theta-move", *model_flags):
        f = model_flag(flag)
        default = f.default
        p.add_argument(flag, type=type(default), default=default, help=f"{f.help} ({default})")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_table1(sub) -> None:
    t1 = sub.add_parser(
        "table1",
        help="the paper's Table I: paired rendered searches without and with attention",
        description="Paired Monte Carlo reproduction of Table I in the built-in offices; "
        "writes episodes.parquet, summary.json, table1.md and PNG plots into --out.",
    )
    t1.add_argument("--episodes", type=int, default=8, help="placements per scene (default 8)")
    t1.add_argument("--out", default="results/table1-quick", help="output folder")
    _add_scenes(t1)
    t1.add_argument(
        "--placement",
        choices=PLACEMENTS,
        default="study",
        help="target placement: study (default: furniture tops and the floor near walls, the "
        "front turned to the room +-30 deg, findable), findable, or uniform",
    )
    ablation = t1.add_argument_group("model variants (for ablations; the first is the default)")
    variants = (
        ("--support", SUPPORTS, "where the belief lives: voxels where the target fits, or "
         "every admissible one"),
        ("--projection", PROJECTIONS, "a salient pixel raises the voxel of a target touching "
         "the seen surface, or the voxel of the seen point"),
        ("--saliency-rule", SALIENCY_RULES, "a voxel is raised by its largest saliency once, "
         "or by every frame's again"),
        ("--aim-basis", AIM_BASES, "AIM's filter bank: 12 filters of 9 x 9 px, or the 32 of "
         "21 x 21 px before"),
        ("--frame-edges", FRAME_EDGES, "the model's b: its fitted frame-edge, elevation, "
         "near-range and hidden terms, or those ignored (b trusted up to the frame's edges, "
         "however much of the target is hidden)"),
    )  # fmt: skip
    for flag, choices, text in variants:
        ablation.add_argument(flag, choices=choices, default=choices[0], help=text)
    _add_study_flags(t1, ("--position-spacing",))
    t1.set_defaults(func=command("jaxsearch.cli.commands", "cmd_table1"))


def _add_table2(sub) -> None:
    t2 = sub.add_parser(
        "table2",
        help="the paper's Table II: paired rendered searches with known and unknown boundaries",
        description="Paired Monte Carlo reproduction of Table II in the built-in offices "
        "(attention on, study placement): each placement searched knowing the boundaries and "
        "not; writes episodes.parquet, summary.json, table2.md and PNG plots into --out.",
    )
    t2.add_argument("--episodes", type=int, default=8, help="placements per scene (default 8)")
    t2.add_argument("--out", default="results/table2-quick", help="output folder")
    _add_scenes(t2)
    _add_study_flags(t2, ("--primary-scan", "--viewing-radius"))
    t2.set_defaults(func=command("jaxsearch.cli.commands", "cmd_table2"))


def _add_merge(sub) -> None:
    mrg = sub.add_parser(
        "merge",
        help="join the per-process result files of a multi-process run",
        description="Join *.part-K-of-N files of jaxsearch run (one per process) in episode order.",
    )
    mrg.add_argument("parts", nargs="+", help="part files (.parquet or .csv)")
    mrg.add_argument("--out", required=True, help="merged .parquet or .csv")
    mrg.set_defaults(func=command("jaxsearch.cli.commands", "cmd_merge"))
