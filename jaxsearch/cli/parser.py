"""The ``jaxsearch`` parser, built without importing JAX: ``jaxsearch --help`` and argument
errors answer at once.  A subcommand's function is imported when it runs
(:func:`_command`); the flags' defaults and choices come from :mod:`jaxsearch.cli.spec`."""

from __future__ import annotations

import argparse
import importlib

from jaxsearch.cli.spec import (
    AIM_BASES,
    BOUNDARIES,
    DEFAULT_POLICY,
    DEFAULT_SLOTS,
    FRAME_EDGES,
    MODEL_FLAGS,
    PLACEMENTS,
    POLICY_NAMES,
    PROJECTIONS,
    SALIENCY_RULES,
    SCORE_KERNELS,
    SCORE_PRECISIONS,
    SUPPORTS,
    ModelFlag,
    model_flag,
)

__all__ = ["add_model_args", "build_parser", "flag_dest"]


def _command(module: str, name: str):
    """The subcommand ``module.name(args) -> int``, imported when it is called."""

    def run(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(module), name)(args)

    run.__qualname__ = run.__name__ = name
    return run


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
        _add_render,
        _add_robot,
        _add_view,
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
    _add_params_file(run)
    add_model_args(run)
    run.set_defaults(func=_command("jaxsearch.cli.run", "cmd_run"))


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
    _add_params_file(tune)
    add_model_args(tune)
    tune.set_defaults(
        func=_command("jaxsearch.cli.tune", "cmd_tune"),
        mode="abstract",
        chunk=DEFAULT_SLOTS,
        score_kernel="xla",
        score_precision="highest",
    )


def _add_params_file(p) -> None:
    p.add_argument(
        "--params",
        dest="params_file",
        default=None,
        metavar="FILE",
        help="every model parameter from a JSON file (jaxsearch tune's params.json); the "
        "model flags that set parameters then stay at their defaults",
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
    t1.set_defaults(func=_command("jaxsearch.cli.commands", "cmd_table1"))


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
    t2.set_defaults(func=_command("jaxsearch.cli.commands", "cmd_table2"))


def _add_merge(sub) -> None:
    mrg = sub.add_parser(
        "merge",
        help="join the per-process result files of a multi-process run",
        description="Join *.part-K-of-N files of jaxsearch run (one per process) in episode order.",
    )
    mrg.add_argument("parts", nargs="+", help="part files (.parquet or .csv)")
    mrg.add_argument("--out", required=True, help="merged .parquet or .csv")
    mrg.set_defaults(func=_command("jaxsearch.cli.commands", "cmd_merge"))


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
    ren.set_defaults(func=_command("jaxsearch.cli.commands", "cmd_render"))


def _add_robot(sub) -> None:
    rob = sub.add_parser(
        "robot",
        help="real-robot sessions: run, record in the simulator, replay",
        description="Sessions that drive a robot with the simulator's own functions.",
    )
    rsub = rob.add_subparsers(dest="robot_command", required=True)
    run = rsub.add_parser("run", help="a session with the console driver and a camera")
    run.add_argument("--config", required=True, help="session JSON (see jaxsearch.robot.cli)")
    run.set_defaults(func=_command("jaxsearch.robot.cli", "cmd_run"))
    rec = rsub.add_parser("record-sim", help="record a session with the simulator driver")
    rec.add_argument("--scene", default="office1", help="built-in scene or MJCF path")
    rec.add_argument("--steps", type=int, default=None, help="stop after N decisions")
    rec.add_argument("--out", required=True, help="new session folder")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--placement", type=int, default=0, help="episode number of the seed")
    rec.add_argument("--max-actions", type=int, default=60)
    rec.add_argument("--attention", action="store_true", help="saliency update after each look")
    rec.add_argument(
        "--mcap", default=None, help="also write the session as this MCAP file (jaxsearch[ros])"
    )
    rec.set_defaults(func=_command("jaxsearch.robot.cli", "cmd_record_sim"))
    rep = rsub.add_parser("replay", help="re-run a session's decisions from its frames")
    rep.add_argument("folder", help="a session folder, or a bag exported from one")
    rep.add_argument(
        "--commanded-pose",
        action="store_true",
        help="pose a bag's frames by the commands, not by its tf",
    )
    rep.set_defaults(func=_command("jaxsearch.robot.cli", "cmd_replay"))
    exp = rsub.add_parser(
        "export",
        help="write a session as an MCAP file or a ROS bag (needs jaxsearch[ros])",
        description="A session folder as ROS messages: frames, camera info, tf, the robot's "
        "pose, each decision and the belief as a PointCloud2 (docs/robot.md).",
    )
    exp.add_argument("folder", help="a session folder")
    exp.add_argument("--out", required=True, help="the bag: FILE.mcap, FILE.bag or a folder")
    exp.add_argument(
        "--format",
        choices=("mcap", "ros2", "ros2-sqlite3", "ros1"),
        default=None,
        help="default: from --out (.mcap, .bag, else a ROS 2 bag folder with MCAP storage)",
    )
    exp.add_argument("--no-belief", action="store_true", help="leave out the belief clouds")
    exp.set_defaults(func=_command("jaxsearch.robot.cli", "cmd_export"))


def _add_view(sub) -> None:
    view = sub.add_parser(
        "view",
        help="a 3D recording of a search for the Rerun viewer (.rrd; needs jaxsearch[viz])",
        description="Write one episode (or a robot session) as a Rerun recording: obstacles, "
        "the belief over time, the robot, its camera frustum, frames and saliency "
        "(docs/view3d.md). Open it with `rerun FILE.rrd`.",
    )
    view.add_argument("--out", default="search.rrd", help="the recording (.rrd)")
    view.add_argument("--session", default=None, help="a robot session folder instead of a run")
    view.add_argument("--scene", default="office1", help="scene name or MJCF path (office1)")
    view.add_argument("--seed", type=int, default=0, help="the run's base seed")
    view.add_argument("--episode", type=int, default=0, help="the episode of the run to show")
    view.add_argument(
        "--mode",
        choices=("abstract", "rendered"),
        default="rendered",
        help="rendered (default): frames and saliency; abstract: beliefs and poses only",
    )
    view.add_argument("--policy", choices=POLICY_NAMES, default=DEFAULT_POLICY)
    view.add_argument(
        "--share",
        type=float,
        default=0.01,
        help="belief voxels shown: p >= SHARE x the largest p (default 0.01)",
    )
    view.add_argument(
        "--max-points", type=int, default=20000, help="at most this many belief voxels a step"
    )
    _add_params_file(view)
    add_model_args(view)
    view.set_defaults(func=_command("jaxsearch.cli.commands", "cmd_view"))


def flag_dest(f: ModelFlag) -> str:
    """The argparse attribute of a model flag."""
    return f.flag.lstrip("-").replace("-", "_")


def add_model_args(p: argparse.ArgumentParser) -> None:
    """The model and attention flags of :data:`MODEL_FLAGS` and the switches beside them."""
    groups = {
        "model": p.add_argument_group("model"),
        "attention": p.add_argument_group("attention (rendered mode)"),
        "boundaries": p.add_argument_group("unknown boundaries (--boundaries unknown)"),
    }
    for f in MODEL_FLAGS:
        default = f.default
        groups[f.group].add_argument(
            f.flag, type=type(default), default=default, help=f"{f.help} (default {default})"
        )
    groups["model"].add_argument(
        "--move-by-cost",
        action="store_true",
        help="where-to-move divides probability by travel time (default: probability only)",
    )
    groups["model"].add_argument(
        "--placement",
        choices=PLACEMENTS,
        default=PLACEMENTS[0],
        help="target placement: detectable from some view (default), any admissible voxel, "
        "or as a study would (furniture tops and the floor near walls, facing the room)",
    )
    groups["boundaries"].add_argument(
        "--boundaries",
        choices=BOUNDARIES,
        default=BOUNDARIES[0],
        help="known (default): the robot knows the search region; unknown (the paper's section "
        "V): it maps obstacles as it looks, searches the union of its viewing spheres that known "
        "free space reaches, starts with a primary scan and moves only over the known floor "
        "(abstract mode: by lines of sight; rendered mode and robot sessions: from the frames' "
        "depth)",
    )
    groups["attention"].add_argument(
        "--attention",
        action="store_true",
        help="AIM saliency + backprojection raise far salient voxels after each failed look",
    )
