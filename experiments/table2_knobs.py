"""Table II one knob at a time: the unknown-boundary condition of the committed run's first N
placements per office with one setting changed, against the same placements at the defaults.

    python experiments/table2_knobs.py --baseline results/table2 --episodes 50 \
        --out results/table2/knobs

Each knob's searches are the committed run's unknown-boundary condition (``jaxsearch.table2
.conditions``: attention on, study placement, the calibrated profile) with one change; placement
i of a scene is episode i of ``table1.scene_key(seed, scene)``, the baseline's own, so every
knob's row pairs with the baseline's unknown row of the same placement.  Rows are chunked and
resumable in OUT/NAME/ (``table1.paired_chunks``); the report (OUT/knobs.md, OUT/knobs.json)
gives per knob the success, the mean actions of found searches, the primary scan's looks and
the finds during it, and the paired difference in actions against the baseline over the
placements both found, with 95% intervals.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from tqdm.auto import tqdm

from jaxsearch import results, table2
from jaxsearch.config import ExecOptions
from jaxsearch.rendered import RenderedSearch
from jaxsearch.results import format_ci, mean_ci95, wilson_ci95
from jaxsearch.scenes import load
from jaxsearch.table1 import DEFAULT_SCENES, Condition, paired_chunks

KNOBS = {
    "scan0": ("--primary-scan 0 (12): no primary scan", {"primary_scan_looks": 0}, {}),
    "scan6": ("--primary-scan 6 (12)", {"primary_scan_looks": 6}, {}),
    "radius3": ("viewing radius 3 m (5 m)", {}, {"viewing_radius_m": 3.0}),
    "near0.25": ("near field 0.25 m (0.75 m)", {"near_field_m": 0.25}, {}),
}
"""name: (what it changes, StaticConfig changes, table2.conditions changes)."""


def read_rows(folder: Path) -> dict[str, np.ndarray]:
    """The rows of a table2 run: its episodes.parquet when finished, else its valid chunks."""
    if (folder / "episodes.parquet").exists():
        return results.read_table(folder / "episodes.parquet")
    parts = []
    for f in sorted((folder / "chunks").glob("*.parquet")):
        episodes = np.asarray(pq.read_table(f, columns=["episode"]).column(0))
        part = results.read_chunk(f, episodes)
        if part is not None:
            parts.append(part)
    if not parts:
        raise SystemExit(f"{folder}: no episodes.parquet and no valid chunk")
    return results.concat_columns(parts)


def run_knob(name, out, scenes, episodes, chunk, seed, bar, **base) -> dict[str, np.ndarray]:
    """The rows of one knob's unknown-boundary searches (resumable in ``out / name``);
    ``base``: the baseline's own :func:`jaxsearch.table2.conditions` arguments."""
    _, config_changes, param_changes = KNOBS[name]
    _, unknown, params = table2.conditions(**{**base, **param_changes})
    unknown = unknown.replace(**config_changes)
    options = ExecOptions(slots=chunk)
    folder = results.open_checkpoints(
        out / name,
        {
            "knob": name,
            "scenes": list(scenes),
            "episodes": episodes,
            "chunk": chunk,
            "seed": seed,
            "version": results.package_version(),
        },  # fmt: skip
        resume=True,
    )

    def conditions_in(scene):
        return [Condition(RenderedSearch(load(scene), unknown, options=options), params, {})]

    parts = [
        part
        for scene in scenes
        for part in paired_chunks(scene, conditions_in, 1, folder, episodes, chunk, seed, bar)
    ]
    return results.concat_columns(parts)


def _unknown_of(base: dict[str, np.ndarray]) -> dict[tuple[str, int], int]:
    rows = np.flatnonzero(base["boundaries"] == "unknown")
    return {(str(base["scene"][i]), int(base["placement"][i])): int(i) for i in rows}


def compare(knob: dict[str, np.ndarray], base: dict[str, np.ndarray]) -> dict:
    """The knob's rows against the baseline's unknown rows of the same placements."""
    index = _unknown_of(base)
    pairs = [(i, index.get((str(knob["scene"][i]), int(knob["placement"][i]))))
             for i in range(len(knob["episode"]))]  # fmt: skip
    missing = sum(j is None for _, j in pairs)
    if missing:
        raise SystemExit(f"{missing} of the knob's placements are not in the baseline")
    ki = np.array([i for i, _ in pairs])
    bi = np.array([j for _, j in pairs])
    for name in ("start_position", "target_x_m", "target_y_m", "target_z_m", "target_yaw_rad"):
        if not np.array_equal(knob[name][ki], base[name][bi]):
            raise SystemExit(f"the knob's placements differ from the baseline's in {name}")
    kf, bf = knob["found"][ki].astype(bool), base["found"][bi].astype(bool)
    both = kf & bf

    def side(cols, idx, found):
        scan = cols["primary_scan_looks"][idx][found]
        in_scan = (cols["actions"][idx][found] <= scan) & (scan > 0)
        return {
            "success": wilson_ci95(int(found.sum()), len(found)),
            "actions": mean_ci95(cols["actions"][idx][found]),
            "scan_looks": mean_ci95(cols["primary_scan_looks"][idx]),
            "found_during_scan": int(in_scan.sum()),
            "moves": mean_ci95(cols["moves"][idx][found]),
        }

    diff = knob["actions"][ki][both] - base["actions"][bi][both]
    return {
        "placements": len(ki),
        "knob": side(knob, ki, kf),
        "baseline": side(base, bi, bf),
        "found_in_both": int(both.sum()),
        "actions_minus_baseline": mean_ci95(diff),
    }


def report(rows: dict[str, dict]) -> str:
    lines = [
        "| knob | placements | success knob / default (%) | actions knob / default (found) "
        "| knob - default, actions (found in both) | scan looks | found during the scan |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in rows.items():
        k, b = r["knob"], r["baseline"]
        lines.append(
            f"| {KNOBS[name][0]} | {r['placements']} | {format_ci(k['success'], 100)} / "
            f"{format_ci(b['success'], 100)} | {format_ci(k['actions'])} / "
            f"{format_ci(b['actions'])} | {format_ci(r['actions_minus_baseline'])} "
            f"({r['found_in_both']}) | {k['scan_looks'][0]:.1f} / {b['scan_looks'][0]:.1f} | "
            f"{k['found_during_scan']} / {b['found_during_scan']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", type=Path, default=Path("results/table2"))
    parser.add_argument("--out", type=Path, default=Path("results/table2/knobs"))
    parser.add_argument("--episodes", type=int, default=50, help="placements per scene")
    parser.add_argument("--chunk", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0, help="the baseline's seed")
    parser.add_argument("--max-actions", type=int, default=60, help="the baseline's (60)")
    parser.add_argument("--primary-scan", type=int, default=12, help="the baseline's (12)")
    parser.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES))
    parser.add_argument("--knobs", nargs="+", default=list(KNOBS), choices=list(KNOBS))
    parser.add_argument("--quiet", action="store_true")
    a = parser.parse_args(argv)
    base = read_rows(a.baseline)
    total = len(a.knobs) * len(a.scenes) * a.episodes
    out: dict[str, dict] = {}
    with tqdm(total=total, unit="ep", disable=a.quiet, desc="knobs", file=sys.stderr) as bar:
        for name in a.knobs:
            base_args = {"max_actions": a.max_actions, "primary_scan_looks": a.primary_scan}
            rows = run_knob(name, a.out, a.scenes, a.episodes, a.chunk, a.seed, bar, **base_args)
            out[name] = compare(rows, base)
    table = report(out)
    print(table)
    results.write_json(
        results.run_metadata(command="experiments/table2_knobs.py", args=vars(a), knobs=out),
        a.out / "knobs.json",
    )
    (a.out / "knobs.md").write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
