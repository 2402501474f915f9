"""The ``jaxsearch`` command.

    jaxsearch run --scene office --episodes 512 --seed 0 --out results/office.parquet

User-facing units: degrees for angles, millimetres for the voxel size; everything else SI.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

from jaxsearch.config import (
    SCORE_KERNELS,
    SCORE_PRECISIONS,
    AttentionParams,
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
)
from jaxsearch.policies import GREEDY, POLICIES


@dataclasses.dataclass(frozen=True)
class ModelFlag:
    """A ``jaxsearch run`` flag that sets one model field: ``owner`` ("config", "params",
    "profile": both model and truth detection profiles, "attention") and ``field`` name it, and
    ``unit`` is the user's unit ("": the field's own SI unit, "mm" or "deg"); the flag's default
    is the field's default in that unit."""

    flag: str
    owner: str
    field: str
    help: str
    unit: str = ""
    group: str = "model"


# (to SI, from SI) of each user-facing unit
_UNITS = {
    "": (lambda v: v, lambda v: v),
    "mm": (lambda v: v / 1000.0, lambda v: v * 1000.0),
    "deg": (math.radians, math.degrees),
}


MODEL_FLAGS = (
    ModelFlag("--voxel-mm", "config", "voxel_size_m", "voxel edge in mm", "mm"),
    ModelFlag("--max-actions", "config", "max_actions", "action budget per episode"),
    ModelFlag("--theta-move", "params", "theta_move", "move threshold"),
    ModelFlag("--p-out", "params", "p_out", "prior mass outside the region"),
    ModelFlag("--d-min", "profile", "d_min_m", "recognizer range start (m)"),
    ModelFlag("--d-max", "profile", "d_max_m", "recognizer range end (m)"),
    ModelFlag(
        "--facing-deg", "params", "facing_limit_rad", "recognizer facing limit (deg)", "deg"
    ),  # fmt: skip
    ModelFlag("--look-time", "params", "look_time_s", "capture+recognition per look (s)"),
    ModelFlag("--speed", "params", "speed_m_per_s", "robot speed (m/s)"),
    ModelFlag(
        "--position-spacing", "config", "position_spacing_m", "candidate position lattice (m)"
    ),  # fmt: skip
    ModelFlag(
        "--kappa", "attention", "kappa", "saliency update p(c)(1 + kappa s(c))", group="attention"
    ),  # fmt: skip
    ModelFlag(
        "--saliency-time",
        "params",
        "saliency_time_s",
        "extra time per look with attention (s)",
        group="attention",
    ),  # fmt: skip
)

_DEFAULTS = {
    "config": StaticConfig(),
    "params": Params(),
    "profile": DetectionProfile(),
    "attention": AttentionParams(),
}


def flag_default(f: ModelFlag):
    """The default of a model flag: its field's default in the user's unit."""
    value = getattr(_DEFAULTS[f.owner], f.field)
    if isinstance(value, int):
        return value
    return round(_UNITS[f.unit][1](value), 9)


def _dest(f: ModelFlag) -> str:
    return f.flag.lstrip("-").replace("-", "_")


def _add_model_args(p: argparse.ArgumentParser) -> None:
    groups = {
        "model": p.add_argument_group("model"),
        "attention": p.add_argument_group("attention (rendered mode)"),
    }
    for f in MODEL_FLAGS:
        default = flag_default(f)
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
        choices=("findable", "uniform"),
        default=StaticConfig().placement,
        help="target placement: detectable from some view (default) or any admissible voxel",
    )
    groups["attention"].add_argument(
        "--attention",
        action="store_true",
        help="AIM saliency + backprojection raise far salient voxels after each failed look",
    )


def scoring_choice(kernel: str, precision: str, backend: str) -> tuple[str, str]:
    """``--score-kernel`` and ``--score-precision`` with "auto" resolved for the JAX ``backend``
    ("cpu", "gpu", ...): on a GPU the Pallas kernel in bf16x3 (the fastest; every checked
    episode identical to the NumPy reference: BENCHMARKS.md), elsewhere XLA in float32.  An
    "auto" precision with a chosen kernel is bf16x3 for "pallas" and float32 otherwise."""
    if kernel == "auto":
        kernel = "pallas" if backend == "gpu" else "xla"
    if precision == "auto":
        precision = "bf16x3" if kernel == "pallas" else "highest"
    return kernel, precision


def fit_scoring(
    a: argparse.Namespace, world, config: StaticConfig, options: ExecOptions
) -> ExecOptions:
    """``options`` with XLA's scoring instead of an "auto"-chosen Pallas kernel when ``world``'s
    dense view tables exceed ``options.dense_tables_max_bytes``: the kernel needs the dense
    tables, and the "auto" layout would keep such a scene compact (``sim.table_layout``)."""
    import jax

    from jaxsearch import sim

    if a.score_kernel != "auto" or options.score_kernel == "xla":
        return options
    kernel, precision = scoring_choice("xla", a.score_precision, jax.default_backend())
    xla = options.replace(score_kernel=kernel, score_precision=precision)
    if sim.table_layout(world, config, xla) == "dense":
        return options
    print(
        "--score-kernel auto: this scene's dense view tables exceed "
        f"{options.dense_tables_max_bytes / 2**30:.1f} GiB, so the scoring is XLA's on compact "
        "tables (--score-kernel pallas forces the kernel and dense tables)",
        file=sys.stderr,
    )
    return xla


def _config_and_params(a: argparse.Namespace) -> tuple[StaticConfig, Params, ExecOptions]:
    import jax

    values: dict[str, dict] = {owner: {} for owner in _DEFAULTS}
    for f in MODEL_FLAGS:
        values[f.owner][f.field] = _UNITS[f.unit][0](getattr(a, _dest(f)))
    config = StaticConfig(placement=a.placement, **values["config"])
    profile = DetectionProfile(**values["profile"])
    params = Params(
        model=profile,
        truth=profile,
        move_by_cost=a.move_by_cost,
        attention=AttentionParams(enabled=a.attention, **values["attention"]),
        **values["params"],
    )
    if a.attention and getattr(a, "mode", "rendered") != "rendered":
        raise ConfigError("--attention needs frames: use it with --mode rendered")
    kernel, precision = scoring_choice(a.score_kernel, a.score_precision, jax.default_backend())
    options = ExecOptions(slots=max(a.chunk, 1), score_kernel=kernel, score_precision=precision)
    return config, params, options


def cmd_table1(a: argparse.Namespace) -> int:
    from jaxsearch import paired
    from jaxsearch.table1 import run_table1

    t0 = time.perf_counter()
    summary = run_table1(
        a.out,
        a.episodes,
        tuple(a.scenes),
        seed=a.seed,
        chunk=a.chunk,
        max_actions=a.max_actions,
        kappa=a.kappa,
        theta_move=a.theta_move,
        position_spacing_m=a.position_spacing,
        resume=a.resume,
        progress=not a.quiet,
    )
    title = f"Table I: {a.episodes} placements x {len(a.scenes)} scenes, seed {a.seed}"
    print(paired.format_table1(summary, title))
    print(
        f"\nwrote {a.out}/ (episodes.parquet, summary.json, table1.md, PNGs) in "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return 0


def cmd_merge(a: argparse.Namespace) -> int:
    from jaxsearch import parallel

    cols = parallel.merge_parts(a.parts, a.out)
    print(f"merged {len(a.parts)} parts, {len(cols['episode'])} episodes, into {a.out}")
    return 0


def cmd_run(a: argparse.Namespace) -> int:
    from jaxsearch import parallel, policies, results
    from jaxsearch.config import config_to_dict, options_to_dict, params_to_dict
    from jaxsearch.montecarlo import run_monte_carlo
    from jaxsearch.scene_world import load_world

    if a.episodes < 1:
        raise ConfigError(f"--episodes = {a.episodes} must be >= 1")
    if a.chunk < 0:
        raise ConfigError(f"--chunk = {a.chunk} must be >= 1, or 0 to size it from memory")
    # before anything touches a JAX backend (jax.distributed requires it)
    rank, procs = parallel.initialize_distributed(a.coordinator, a.num_processes, a.process_id)
    config, params, options = _config_and_params(a)
    policy = policies.by_name(a.policy)
    out = Path(a.out)
    if out.suffix not in (".parquet", ".csv"):
        raise ConfigError(f"--out {out}: use a .parquet or .csv file name")
    search = None
    if a.mode == "rendered":
        from jaxsearch.calibration import rendered_params
        from jaxsearch.rendered import RenderedSearch, rendered_frames
        from jaxsearch.scenes import resolve

        # the model is the profile calibrated to the pixel recognizer, which decides the looks
        params = rendered_params(**{
            k: getattr(params, k)
            for k in ("theta_move", "p_out", "look_time_s", "speed_m_per_s", "move_by_cost",
                      "saliency_time_s", "attention")
        })  # fmt: skip
        search = RenderedSearch(resolve(a.scene), config, options=options, policy=policy)
        world = search.world
    else:
        world = load_world(a.scene, config)
    options = fit_scoring(a, world, config, options)
    print(
        f"scene {world.name}: grid {world.shape} at {config.voxel_size_m * 1000:.0f} mm, "
        f"{world.num_admissible} admissible voxels, {world.num_positions} positions, "
        f"{config.num_views} views",
        file=sys.stderr,
    )
    first, count = parallel.process_slice(a.episodes, rank, procs)
    if procs > 1:
        out = parallel.part_path(out, rank, procs)
    devices = 1 if search is not None else a.devices
    if a.chunk == 0:  # sized from the device's memory and the per-episode footprint
        slots = parallel.slots_for_memory(world, config, params, options)
        a.chunk = min(slots, a.episodes)
        options = options.replace(slots=a.chunk)
        print(f"--chunk 0: {slots} episodes fit in half the device memory", file=sys.stderr)
    if search is not None and search.options != rendered_frames(options):
        # the search holds its options (the scoring or slots changed above)
        search = RenderedSearch(search.scene, config, world=world, options=options, policy=policy)
    t0 = time.perf_counter()
    chunks = out.with_name(out.name + ".chunks")
    cols = run_monte_carlo(
        world,
        config,
        params,
        count,
        a.seed,
        chunk=a.chunk,
        checkpoint_dir=chunks,
        resume=a.resume,
        progress=not a.quiet,
        search=search,
        first_episode=first,
        devices=devices,
        options=options,
        policy=policy,
    )
    wall = time.perf_counter() - t0
    (results.write_csv if out.suffix == ".csv" else results.write_parquet)(cols, out)
    summary = results.summarize(cols)
    if "false_alarm" in cols:
        summary["false_alarms"] = int(sum(bool(x) for x in cols["false_alarm"]))
    meta = results.run_metadata(
        command="jaxsearch run",
        mode=a.mode,
        scene=a.scene,
        episodes=a.episodes,
        process={"id": rank, "count": procs, "first_episode": first, "episodes": count},
        seed=a.seed,
        config=config_to_dict(config),
        options=options_to_dict(options),
        policy=policy.name,
        params=params_to_dict(params),
        wall_s=wall,
        summary=summary,
    )
    results.write_json(meta, out.with_suffix(".json"))
    shutil.rmtree(chunks, ignore_errors=True)  # everything is in the final file now
    print(
        results.format_summary(
            summary, title=f"{world.name} ({a.mode}): {a.episodes} episodes, seed {a.seed}"
        )
    )
    if "false_alarms" in summary:
        print(f"false alarms (found, but the match was not the target): {summary['false_alarms']}")
    print(f"\nwrote {out} and {out.with_suffix('.json')} ({wall:.1f} s)", file=sys.stderr)
    return 0


def cmd_render(a: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from jaxsearch.render import Renderer, frame_images
    from jaxsearch.scenes import resolve

    scene = resolve(a.scene)
    if a.pose is None:
        lo, hi = np.array(scene.region_lo), np.array(scene.region_hi)
        x, y, yaw = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0
    else:
        x, y, yaw = a.pose[0], a.pose[1], math.radians(a.pose[2])
    if a.width < 8 or a.height < 8:
        raise ConfigError(f"--size {a.width} {a.height}: width and height must be >= 8 pixels")
    renderer = Renderer(scene, a.width, a.height)
    frame = renderer.render(x, y, yaw, math.radians(a.pan), math.radians(a.tilt))
    color, depth = frame_images(frame)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    depth_path = out.with_name(out.stem + "_depth" + out.suffix)
    if not (cv2.imwrite(str(out), color) and cv2.imwrite(str(depth_path), depth)):
        raise ConfigError(f"--out {out}: could not write the image (use .png)")
    print(f"wrote {out} and {depth_path} (camera at x={x:.2f} y={y:.2f} m)", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxsearch",
        description="Batch simulator for active visual search (Rasouli & Tsotsos; Ye & Tsotsos).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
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
        default=256,
        help="episodes per device call / checkpoint; 0: as many as fit in half the device memory",
    )
    run.add_argument("--resume", action="store_true", help="continue an interrupted run")
    par = run.add_argument_group("devices and processes (jaxsearch.parallel)")
    par.add_argument(
        "--devices", type=int, default=None, help="local devices to split episodes over (all)"
    )
    par.add_argument("--coordinator", default=None, help="host:port of process 0 (multi-process)")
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
    _add_model_args(run)
    run.set_defaults(func=cmd_run)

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
    t1.add_argument("--max-actions", type=int, default=60)
    t1.add_argument("--kappa", type=float, default=20.0, help="saliency update kappa")
    t1.add_argument(
        "--theta-move", type=float, default=0.05, help="coverage below which the robot moves"
    )
    t1.add_argument(
        "--position-spacing", type=float, default=1.0, help="candidate-position lattice (m)"
    )
    t1.add_argument("--resume", action="store_true", help="continue an interrupted run")
    t1.add_argument("--quiet", action="store_true", help="no progress bar")
    t1.set_defaults(func=cmd_table1)

    mrg = sub.add_parser(
        "merge",
        help="join the per-process result files of a multi-process run",
        description="Join *.part-K-of-N files of jaxsearch run (one per process) in episode order.",
    )
    mrg.add_argument("parts", nargs="+", help="part files (.parquet or .csv)")
    mrg.add_argument("--out", required=True, help="merged .parquet or .csv")
    mrg.set_defaults(func=cmd_merge)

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

    from jaxsearch.robot.cli import add_parser as add_robot_parser

    add_robot_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "size", None) is not None:
        args.width, args.height = args.size
    from jaxsearch.robot.session import SessionError
    from jaxsearch.robot.sources import CameraError

    try:
        return args.func(args)
    except (ConfigError, ValueError, FileExistsError, SessionError, CameraError) as exc:
        print(f"jaxsearch: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
