"""``jaxsearch run``: a Monte Carlo batch of episodes, one row each, with its record."""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from jaxsearch import parallel, policies, results
from jaxsearch.cli.flags import config_and_params, fit_scoring
from jaxsearch.config import (
    ConfigError,
    ExecOptions,
    Params,
    StaticConfig,
    config_to_dict,
    num_views,
    options_to_dict,
    params_to_dict,
)
from jaxsearch.montecarlo import run_monte_carlo
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.policies import Policy
from jaxsearch.scene_world import voxelize
from jaxsearch.scenes import resolve
from jaxsearch.scenes.mjcf import check_grid_size, physical_memory_bytes
from jaxsearch.sim import check_seed
from jaxsearch.world import World

__all__ = ["LARGE_GRID", "RunSetup", "build_world", "cmd_run", "set_up_run"]

LARGE_GRID = 20_000_000
"""Voxels above which ``jaxsearch run`` says that building the world can take minutes."""

# the run's params that a rendered run keeps (the model is the profile calibrated to the pixel
# recognizer, which decides the looks)
_RENDERED_KEEPS = (
    "theta_move",
    "p_out",
    "look_time_s",
    "speed_m_per_s",
    "move_by_cost",
    "saliency_time_s",
    "attention",
)


@dataclasses.dataclass
class RunSetup:
    """What a run needs, resolved from the command line."""

    world: World
    config: StaticConfig
    params: Params
    options: ExecOptions
    policy: Policy
    search: object | None  # a RenderedSearch in rendered mode


def build_world(name: str, config: StaticConfig, camera_height_m: float = CAMERA_HEIGHT_M) -> World:
    """The abstract-mode world of ``--scene NAME``, its lines of sight from a camera
    ``camera_height_m`` (m) up (its grid's size checked first; a note on stderr when building
    it can take minutes)."""
    scene = resolve(name)
    voxels = check_grid_size(scene, config.voxel_size_m)
    if voxels > LARGE_GRID:
        print(
            f"scene {scene.name}: {voxels:.3g} voxels; building its world (line of sight "
            "from every candidate position) can take minutes",
            file=sys.stderr,
            flush=True,
        )
    return voxelize(scene, config, camera_height_m)


def set_up_run(a: argparse.Namespace) -> RunSetup:
    """The world (or rendered search), config, params, options and policy of ``a``; "auto"
    scoring fitted to the scene, and ``--chunk 0`` sized to the device's memory."""
    config, params, options = config_and_params(a)
    policy = policies.by_name(a.policy)
    search = None
    if a.mode == "rendered":
        from jaxsearch.calibration import rendered_params
        from jaxsearch.rendered import RenderedSearch

        params = rendered_params(**{k: getattr(params, k) for k in _RENDERED_KEEPS})
        search = RenderedSearch(resolve(a.scene), config, options=options, policy=policy)
        world = search.world
    else:
        world = build_world(a.scene, config, float(params.view.camera_height_m))
    options = fit_scoring(a, world, config, options)
    if a.chunk == 0:  # sized from the device's memory and the per-episode footprint
        slots = parallel.slots_for_memory(world, config, params, options)
        a.chunk = min(slots, a.episodes)
        options = options.replace(slots=a.chunk)
        print(f"--chunk 0: {slots} episodes fit in half the device memory", file=sys.stderr)
    if search is not None:
        from jaxsearch.rendered import RenderedSearch, rendered_options

        if search.options != rendered_options(options):  # the scoring or the slots changed
            search = RenderedSearch(
                search.scene, config, world=world, options=options, policy=policy
            )
    return RunSetup(world, config, params, options, policy, search)


def cmd_run(a: argparse.Namespace) -> int:
    if a.episodes < 1:
        raise ConfigError(f"--episodes = {a.episodes} must be >= 1")
    if a.chunk < 0:
        raise ConfigError(f"--chunk = {a.chunk} must be >= 1, or 0 to size it from memory")
    out = Path(a.out)
    if out.suffix not in (".parquet", ".csv"):
        raise ConfigError(f"--out {out}: use a .parquet or .csv file name")
    check_seed(a.seed)  # the seed's range, before any work
    if a.expected and a.mode != "abstract":
        raise ConfigError(
            f"--expected with --mode {a.mode}: abstract mode only (a rendered look's verdict "
            "is the recognizer's, not a draw from b)"
        )
    row_bytes = 8 * (2 * a.max_actions + 24)  # one result row, its logs included
    if a.episodes * row_bytes > physical_memory_bytes() // 2:
        raise ConfigError(
            f"--episodes = {a.episodes}: their rows take about "
            f"{a.episodes * row_bytes / 2**30:.0f} GiB, more than half of this machine's memory; "
            "run fewer per call (the rows of seed s, episodes i.. are those of any split: "
            "several runs with --num-processes, or jaxsearch.montecarlo in parts)"
        )
    results.check_writable(out)
    # before anything touches a JAX backend (jax.distributed requires it)
    rank, procs = parallel.initialize_distributed(
        a.coordinator, a.num_processes, a.process_id, a.coordinator_timeout
    )
    if a.devices is not None:  # before the world is built
        import jax

        have = jax.local_device_count()
        if not 1 <= a.devices <= have:
            raise ConfigError(
                f"--devices = {a.devices}: this process has {have}; allowed 1..{have}"
            )
    run = set_up_run(a)
    world, config = run.world, run.config
    print(
        f"scene {world.name}: grid {world.shape} at {config.voxel_size_m * 1000:.0f} mm, "
        f"{world.num_admissible} admissible voxels, {world.num_positions} positions, "
        f"{num_views(config, run.params)} views",
        file=sys.stderr,
    )
    first, count = parallel.process_slice(a.episodes, rank, procs)
    if procs > 1:
        out = parallel.part_path(out, rank, procs)
    t0 = time.perf_counter()
    chunks = out.with_name(out.name + ".chunks")
    cols = run_monte_carlo(
        world,
        config,
        run.params,
        count,
        a.seed,
        chunk=a.chunk,
        checkpoint_dir=chunks,
        resume=a.resume,
        progress=not a.quiet,
        search=run.search,
        first_episode=first,
        devices=1 if run.search is not None else a.devices,
        options=run.options,
        policy=run.policy,
        expected=a.expected,
    )
    wall = time.perf_counter() - t0
    process = {"id": rank, "count": procs, "first_episode": first, "episodes": count}
    _write_outputs(a, run, cols, out, process, wall)
    shutil.rmtree(chunks, ignore_errors=True)  # everything is in the final file now
    return 0


def _write_outputs(a, run: RunSetup, cols, out: Path, process: dict, wall: float) -> None:
    """The rows, the JSON record beside them, and the summary table on stdout."""
    (results.write_csv if out.suffix == ".csv" else results.write_parquet)(cols, out)
    summary = results.summarize(cols)
    if "false_alarm" in cols:
        summary["false_alarms"] = int(sum(bool(x) for x in cols["false_alarm"]))
    if "p_found" in cols:
        summary["expected"] = results.summarize_expected(cols)
    if run.config.boundaries == "unknown":
        summary["unknown_boundaries"] = {
            "primary_scan_looks": float(np.mean(cols["primary_scan_looks"])),
            "map_known_fraction_final": float(np.mean(cols["map_known_fraction_final"])),
            "region_voxels_final": float(np.mean(cols["region_voxels_final"])),
        }
    meta = results.run_metadata(
        command="jaxsearch run",
        mode=a.mode,
        scene=a.scene,
        episodes=a.episodes,
        process=process,
        seed=a.seed,
        config=config_to_dict(run.config),
        options=options_to_dict(run.options),
        policy=run.policy.name,
        params=params_to_dict(run.params),
        wall_s=wall,
        summary=summary,
    )
    results.write_json(meta, out.with_suffix(".json"))
    title = f"{run.world.name} ({a.mode}): {a.episodes} episodes, seed {a.seed}"
    print(results.format_summary(summary, title=title))
    if "expected" in summary:
        print(results.format_expected(summary["expected"]))
    if "false_alarms" in summary:
        print(f"false alarms (found, but the match was not the target): {summary['false_alarms']}")
    if "unknown_boundaries" in summary:
        u = summary["unknown_boundaries"]
        print(
            "unknown boundaries, means over all episodes: primary scan "
            f"{u['primary_scan_looks']:.1f} looks; at the end the region holds "
            f"{u['region_voxels_final']:.0f} voxels and the map knows "
            f"{100 * u['map_known_fraction_final']:.1f}% of the free voxels"
        )
    print(f"\nwrote {out} and {out.with_suffix('.json')} ({wall:.1f} s)", file=sys.stderr)
