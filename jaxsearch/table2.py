"""The paper's Table II at scale: paired rendered searches with known and unknown boundaries.

In each scene (default the three built-in MJCF offices) N placements (robot start, target voxel
and yaw, the study protocol of Table I) are drawn; every placement is searched in rendered mode
twice with attention on (the paper's attentive search), once knowing the environment's
boundaries and obstacles and once not (:mod:`jaxsearch.boundaries`: the primary scan, the map
from each frame's depth, the region that grows by viewing spheres, moves over the known floor).
Both conditions use the same draws (placement i of a scene is episode i of its key, checked).
Chunked and resumable like :mod:`jaxsearch.table1`.

Outputs in DIR: ``episodes.parquet`` (one row per episode and condition; ``boundaries`` says
which), ``summary.json`` (:func:`summarize_table2` plus the run's config, seeds, versions and
device), ``table2.md`` (ours beside the paper's 8.5 / 19 actions, 417 / 893 s, 3.07 / 3.77 m)
and ``distributions.png``, ``paired.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from jaxsearch import paired, results
from jaxsearch.calibration import rendered_params
from jaxsearch.config import (
    ExecOptions,
    Params,
    StaticConfig,
    config_to_dict,
    options_to_dict,
    params_to_dict,
)
from jaxsearch.rendered import RenderedSearch
from jaxsearch.results import format_ci, mean_ci95, wilson_ci95
from jaxsearch.scenes import load
from jaxsearch.table1 import (
    DEFAULT_SCENES,
    Condition,
    check_study,
    condition_params,
    paired_chunks,
)

__all__ = ["PAPER_TABLE2", "conditions", "format_table2", "run_table2", "summarize_table2"]

PAPER_TABLE2 = {
    "known": {"actions": 8.5, "time_s": 417.44, "distance_m": 3.07},
    "unknown": {"actions": 19.0, "time_s": 892.78, "distance_m": 3.77},
}
"""Rasouli & Tsotsos, Table II: the averages of their attentive searches on the robot."""

METRICS = (
    ("actions", "No. actions", 1.0),
    ("time_s", "Time (s)", 1.0),
    ("distance_m", "Distance travelled (m)", 1.0),
)
BY = "unknown"  # the bool condition column the paired analysis splits on (derived, not stored)
NAMES = ("known boundaries", "unknown boundaries")


def conditions(
    max_actions: int = 60,
    kappa: float = 20.0,
    theta_move: float = 0.05,
    primary_scan_looks: int = 12,
    viewing_radius_m: float = 5.0,
) -> tuple[StaticConfig, StaticConfig, Params]:
    """(known-boundary config, unknown-boundary config, params) of the experiment: Table I's
    attentive search (calibrated profile, study placement, ``kappa``, ``theta_move``), the
    unknown condition with its primary scan and viewing radius."""
    known = StaticConfig(max_actions=max_actions, placement="study")
    unknown = known.replace(boundaries="unknown", primary_scan_looks=primary_scan_looks)
    base = rendered_params().replace(theta_move=theta_move, viewing_radius_m=viewing_radius_m)
    return known, unknown, condition_params(base, True, kappa)


def run_table2(
    out_dir: str | Path,
    episodes: int,
    scenes: tuple[str, ...] = DEFAULT_SCENES,
    seed: int = 0,
    chunk: int = 64,
    max_actions: int = 60,
    kappa: float = 20.0,
    theta_move: float = 0.05,
    primary_scan_looks: int = 12,
    viewing_radius_m: float = 5.0,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the experiment and write its outputs; returns the summary.

    ``scenes`` are MJCF files, built-in scenes or set names (:data:`jaxsearch.table1.SCENE_SETS`).
    ``max_actions`` bounds both conditions; ``primary_scan_looks`` and ``viewing_radius_m``
    (``StaticConfig`` and ``Params``) set the unknown-boundary search; the model is otherwise
    Table I's with attention on (calibrated profile, study placement, ``kappa``,
    ``theta_move``)."""
    scenes = check_study(out_dir, episodes, scenes, seed, chunk)
    out = Path(out_dir)
    chunk = min(chunk, episodes)
    known, unknown, params = conditions(
        max_actions, kappa, theta_move, primary_scan_looks, viewing_radius_m
    )
    options = ExecOptions(slots=chunk)
    fingerprint = {
        "experiment": "table2",
        "version": results.package_version(),
        "scenes": list(scenes),
        "episodes": episodes,
        "seed": seed,
        "chunk": chunk,
        "kappa": kappa,
        "config": config_to_dict(known),
        "unknown_config": config_to_dict(unknown),
        "options": options_to_dict(options),
        "params": params_to_dict(params),
    }
    chunks = results.open_checkpoints(out / "chunks", fingerprint, resume)

    def conditions_in(scene: str) -> list[Condition]:
        mjcf = load(scene)
        return [
            Condition(RenderedSearch(mjcf, cfg, options=options), params, {})
            for cfg in (known, unknown)
        ]

    total = 2 * episodes * len(scenes)
    with tqdm(total=total, unit="ep", disable=not progress, desc="table2") as bar:
        parts = [
            part
            for scene in scenes
            for part in paired_chunks(scene, conditions_in, 2, chunks, episodes, chunk, seed, bar)
        ]
    return write_outputs(results.concat_columns(parts), out, fingerprint)


def _flagged(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {**cols, BY: np.asarray(cols["boundaries"]) == "unknown"}


def summarize_table2(cols: dict[str, np.ndarray]) -> dict[str, Any]:
    """Both conditions' success and means over found searches (95% intervals), the unknown
    condition's primary scan and final map, and the paired comparison (JSON-able)."""
    cols = _flagged(cols)
    out: dict[str, Any] = {"conditions": {}}
    for label, on in (("known", False), ("unknown", True)):
        c = paired.condition(cols, on, BY)
        found = c["found"].astype(bool)
        cond: dict[str, Any] = {
            "episodes": int(len(found)),
            "success": wilson_ci95(int(found.sum()), len(found)),
            "found": int(found.sum()),
            "moved_share_of_found": wilson_ci95(int(c["moved"][found].sum()), int(found.sum())),
        }
        for metric, _, _ in METRICS:
            cond[metric] = mean_ci95(c[metric][found])
        cond["primary_scan_looks"] = mean_ci95(c["primary_scan_looks"].astype(float))
        cond["map_known_fraction_final"] = mean_ci95(c["map_known_fraction_final"])
        cond["false_alarms"] = int(c["false_alarm"].astype(bool).sum())
        out["conditions"][label] = cond
    p = paired.pairs(cols, BY)
    both = p["found_off"].astype(bool) & p["found_on"].astype(bool)
    n = int(both.sum())
    f0, f1 = p["found_off"].astype(bool), p["found_on"].astype(bool)
    a0, a1 = p["actions_off"][both], p["actions_on"][both]
    out["paired"] = {
        "placements": int(len(p["scene"])),
        "found_in_both": n,
        "found_known_only": int((f0 & ~f1).sum()),
        "found_unknown_only": int((~f0 & f1).sum()),
        "more_actions_unknown": wilson_ci95(int((a1 > a0).sum()), n),
        "same_actions": wilson_ci95(int((a1 == a0).sum()), n),
        "fewer_actions_unknown": wilson_ci95(int((a1 < a0).sum()), n),
        **{
            f"{metric}_unknown_minus_known": mean_ci95(
                (p[f"{metric}_on"][both] - p[f"{metric}_off"][both]).astype(float)
            )
            for metric, _, _ in METRICS
        },
        **{
            f"{metric}_ratio_of_means": _ratio(p[f"{metric}_on"][both], p[f"{metric}_off"][both])
            for metric, _, _ in METRICS
        },
    }
    out["paper"] = {"table2": PAPER_TABLE2}
    return out


def _ratio(on: np.ndarray, off: np.ndarray) -> float | None:
    """mean(on) / mean(off), None where undefined (no pairs, or a zero mean)."""
    if len(on) == 0 or float(np.mean(off)) == 0.0:
        return None
    return float(np.mean(on) / np.mean(off))


def format_table2(summary: dict[str, Any], title: str = "") -> str:
    """Markdown in the paper's layout (means over found searches, [95% CI]) beside the
    paper's value, then success, the primary scan and the paired comparison."""
    c, pr, paper = summary["conditions"], summary["paired"], summary["paper"]["table2"]
    lines = [f"## {title}", ""] if title else []
    lines += ["| method | known boundaries | unknown boundaries |", "| --- | --- | --- |"]
    lines.append(
        "| searches (found / run) | "
        + " | ".join(f"{c[k]['found']} / {c[k]['episodes']}" for k in ("known", "unknown"))
        + " |"
    )
    for metric, name, scale in METRICS:
        cells = [
            f"{format_ci(c[k][metric], scale)} (paper {paper[k][metric]:g})"
            for k in ("known", "unknown")
        ]
        lines.append(f"| *{name}* | " + " | ".join(cells) + " |")
    ratio = pr["actions_ratio_of_means"]
    paper_ratio = paper["unknown"]["actions"] / paper["known"]["actions"]
    lines += [
        "",
        f"Success: {format_ci(c['known']['success'], 100)} % known, "
        f"{format_ci(c['unknown']['success'], 100)} % unknown. Unknown boundaries: primary scan "
        f"{format_ci(c['unknown']['primary_scan_looks'])} looks; at the end the robot knew "
        f"{format_ci(c['unknown']['map_known_fraction_final'], 100)} % of the free voxels.",
        "",
        f"Paired placements found in both: {pr['found_in_both']} of {pr['placements']} "
        f"(known only {pr['found_known_only']}, unknown only {pr['found_unknown_only']}). "
        f"Unknown boundaries took more actions in {format_ci(pr['more_actions_unknown'], 100)} "
        f"% of them, the same in {format_ci(pr['same_actions'], 100)} %, fewer in "
        f"{format_ci(pr['fewer_actions_unknown'], 100)} %; unknown minus known: "
        f"{format_ci(pr['actions_unknown_minus_known'])} actions, "
        f"{format_ci(pr['time_s_unknown_minus_known'])} s, "
        f"{format_ci(pr['distance_m_unknown_minus_known'])} m per pair; actions, ratio of the "
        f"means: {'-' if ratio is None else f'{ratio:.2f}'} (paper {paper_ratio:.2f}).",
    ]
    return "\n".join(lines)


def write_outputs(cols: dict[str, np.ndarray], out: Path, fingerprint: dict) -> dict[str, Any]:
    """episodes.parquet, summary.json, table2.md and the plots of finished results."""
    order = np.lexsort((cols["boundaries"], cols["placement"], cols["scene"]))
    cols = {k: v[order] for k, v in cols.items()}
    results.write_parquet(cols, out / "episodes.parquet")
    summary = summarize_table2(cols)
    meta = results.run_metadata(command="table2", run=fingerprint, summary=summary)
    results.write_json(meta, out / "summary.json")
    title = (
        f"Table II: {fingerprint['episodes']} placements x {len(fingerprint['scenes'])} scenes, "
        f"seed {fingerprint['seed']}, rendered mode, attention on, study placement"
    )
    tmp = out / "table2.md.tmp"
    tmp.write_text(format_table2(summary, title) + "\n")
    tmp.replace(out / "table2.md")
    flagged = _flagged(cols)
    paired.plot_distributions(flagged, out / "distributions.png", BY, NAMES)
    paired.plot_paired(flagged, out / "paired.png", BY, NAMES)
    return summary
