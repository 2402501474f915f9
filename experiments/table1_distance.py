"""Paired Table I results binned by the distance from the robot's start to the target.

    python experiments/table1_distance.py results/table1

For every placement found in both conditions: actions with attention minus without, and the
shares of fewer / more, in bins of the horizontal start-to-target distance (m): within the
recognizer's range (< 3), beyond it but within stereo (3 - 5), beyond stereo (> 5).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from jaxsearch import paired, results
from jaxsearch.config import StaticConfig
from jaxsearch.scene_world import voxelize
from jaxsearch.scenes import load

BINS = ((0.0, 3.0), (3.0, 5.0), (5.0, np.inf))


def main(argv=None) -> int:
    folder = Path((argv or sys.argv[1:] or ["results/table1"])[0])
    cols = results.read_table(folder / "episodes.parquet")
    run = json.loads((folder / "summary.json").read_text())["run"]
    config = StaticConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in run["config"].items()}
    )
    p = paired.pairs(cols)
    off = ~cols["attention"].astype(bool)
    dist = np.empty(len(p["scene"]))
    for scene in np.unique(p["scene"]):
        pos = np.asarray(voxelize(load(str(scene)), config).positions)
        rows = off & (cols["scene"] == scene)
        by_placement = dict(
            zip(
                cols["placement"][rows],
                np.hypot(
                    pos[cols["start_position"][rows], 0] - cols["target_x_m"][rows],
                    pos[cols["start_position"][rows], 1] - cols["target_y_m"][rows],
                ),
                strict=True,
            )
        )
        sel = p["scene"] == scene
        dist[sel] = [by_placement[k] for k in p["placement"][sel]]
    both = p["found_off"].astype(bool) & p["found_on"].astype(bool)
    diff = (p["actions_on"] - p["actions_off"]).astype(float)
    print("| start to target (m) | pairs | actions with - without | fewer | more |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for lo, hi in BINS:
        s = both & (dist >= lo) & (dist < hi)
        if not s.any():  # no pair this far (the paper-like rooms end within 5 m)
            print(f"| {lo:g} - {hi:g} | 0 | - | - | - |")
            continue
        print(
            f"| {lo:g} - {hi:g} | {int(s.sum())} | {diff[s].mean():+.2f} | "
            f"{np.mean(diff[s] < 0):.0%} | {np.mean(diff[s] > 0):.0%} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
