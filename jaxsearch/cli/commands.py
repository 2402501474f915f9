"""``jaxsearch table1``, ``table2``, ``merge``, ``render`` and ``view``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from jaxsearch.config import ConfigError

__all__ = ["cmd_merge", "cmd_render", "cmd_table1", "cmd_table2", "cmd_view"]


def _check_study_flags(a: argparse.Namespace) -> float:
    """ConfigError for a paired study's bad counts, before any work; the start time."""
    if a.episodes < 1:
        raise ConfigError(f"--episodes = {a.episodes} must be >= 1 (placements per scene)")
    if a.chunk < 1:
        raise ConfigError(f"--chunk = {a.chunk} must be >= 1 (placements per chunk)")
    return time.perf_counter()


def _study_args(a: argparse.Namespace) -> dict:
    """The arguments every paired study takes from its flags."""
    return {
        "out_dir": a.out, "episodes": a.episodes, "scenes": tuple(a.scenes), "seed": a.seed,
        "chunk": a.chunk, "max_actions": a.max_actions, "kappa": a.kappa,
        "theta_move": a.theta_move, "resume": a.resume, "progress": not a.quiet,
    }  # fmt: skip


def _report_study(out: str, table: str, t0: float) -> int:
    """Print a finished study's table and what it wrote."""
    print((Path(out) / table).read_text().rstrip())
    print(
        f"\nwrote {out}/ (episodes.parquet, summary.json, {table}, PNGs) in "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return 0


def cmd_table1(a: argparse.Namespace) -> int:
    from jaxsearch.table1 import run_table1

    t0 = _check_study_flags(a)
    run_table1(
        **_study_args(a),
        position_spacing_m=a.position_spacing,
        placement=a.placement,
        support=a.support,
        projection=a.projection,
        saliency_rule=a.saliency_rule,
        aim_basis=a.aim_basis,
        frame_edges=a.frame_edges,
    )
    return _report_study(a.out, "table1.md", t0)


def cmd_table2(a: argparse.Namespace) -> int:
    from jaxsearch.table2 import run_table2

    t0 = _check_study_flags(a)
    run_table2(
        **_study_args(a),
        primary_scan_looks=a.primary_scan,
        viewing_radius_m=a.viewing_radius,
    )
    return _report_study(a.out, "table2.md", t0)


def cmd_merge(a: argparse.Namespace) -> int:
    from jaxsearch import parallel

    cols = parallel.merge_parts(a.parts, a.out)
    print(f"merged {len(a.parts)} parts, {len(cols['episode'])} episodes, into {a.out}")
    return 0


def cmd_render(a: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from jaxsearch.render import Renderer, frame_images
    from jaxsearch.scenes import resolve

    out = Path(a.out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: use a .png file name (the depth is a 16-bit PNG)")
    from jaxsearch.results import check_writable

    check_writable(out)
    values = [("--pan", a.pan), ("--tilt", a.tilt)] + [("--pose", v) for v in a.pose or ()]
    for flag, v in values:
        if not math.isfinite(v):
            raise ConfigError(f"{flag}: {v} is not a finite number")
    if a.width < 8 or a.height < 8:
        raise ConfigError(f"--size {a.width} {a.height}: width and height must be >= 8 pixels")
    scene = resolve(a.scene)
    if a.pose is not None:
        lo, hi = scene.region_lo, scene.region_hi
        if not (lo[0] <= a.pose[0] <= hi[0] and lo[1] <= a.pose[1] <= hi[1]):
            raise ConfigError(
                f"--pose {a.pose[0]} {a.pose[1]}: outside the scene's region x in "
                f"[{lo[0]}, {hi[0]}], y in [{lo[1]}, {hi[1]}] m"
            )
    if a.pose is None:
        lo, hi = np.array(scene.region_lo), np.array(scene.region_hi)
        x, y, yaw = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0
    else:
        x, y, yaw = a.pose[0], a.pose[1], math.radians(a.pose[2])
    renderer = Renderer(scene, a.width, a.height)
    frame = renderer.render(x, y, yaw, math.radians(a.pan), math.radians(a.tilt))
    color, depth = frame_images(frame)
    out.parent.mkdir(parents=True, exist_ok=True)
    depth_path = out.with_name(out.stem + "_depth" + out.suffix)
    if not (cv2.imwrite(str(out), color) and cv2.imwrite(str(depth_path), depth)):
        raise ConfigError(f"--out {out}: could not write the image (use .png)")
    print(f"wrote {out} and {depth_path} (camera at x={x:.2f} y={y:.2f} m)", file=sys.stderr)
    return 0


def cmd_view(a: argparse.Namespace) -> int:
    from jaxsearch import view3d
    from jaxsearch.errors import require_extra

    require_extra("rerun", "viz")  # before the episode is run
    if not 0 < a.share <= 1:
        raise ConfigError(f"--share = {a.share}; allowed (0, 1]")
    if a.max_points < 1:
        raise ConfigError(f"--max-points = {a.max_points}; allowed >= 1")
    if a.episode < 0:
        raise ConfigError(f"--episode = {a.episode}; allowed >= 0")
    out = Path(a.out)
    if out.suffix != ".rrd" or not out.parent.is_dir():
        raise ConfigError(f"--out {a.out}: expected FILE.rrd in an existing folder")
    kw = {"share": a.share, "max_points": a.max_points}
    if a.session is not None:
        out = view3d.record_session(a.session, a.out, **kw)
    else:
        from jaxsearch.cli.run import set_up_run

        a.chunk, a.score_kernel, a.score_precision = 1, "xla", "highest"
        run = set_up_run(a)
        if run.search is not None:
            out = view3d.record_rendered_episode(run.search, run.params, a.seed, a.episode,
                                                 a.out, **kw)  # fmt: skip
        else:
            out = view3d.record_abstract_episode(run.world, run.config, run.params, a.seed,
                                                 a.episode, a.out, run.policy, **kw)  # fmt: skip
    print(f"wrote {out}: open it with `rerun {out}`")
    return 0
