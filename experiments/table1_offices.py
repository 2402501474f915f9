"""Paired Table I results per office and per kind of site (furniture top or floor).

    python experiments/table1_offices.py results/table1-paperlike

For the Move pairs (found in both conditions, not No-Move in both): how many, the mean of the
actions with attention minus without with its 95% interval (normal approximation), and the
shares with fewer / more actions; per scene, then for targets on furniture tops (centre above
0.3 m) and on the floor.  Prints Markdown.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from jaxsearch import results

TOP_ABOVE_M = 0.3
"""A target whose centre is higher than this stands on furniture (a floor target's centre is
at about its half edge, 0.15 m, plus up to a voxel)."""


def move_pairs(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row without attention, row with it, whether it is a Move pair) of every placement."""
    off = np.flatnonzero(~cols["attention"].astype(bool))
    on = np.flatnonzero(cols["attention"].astype(bool))
    where = {(cols["scene"][i], int(cols["episode"][i])): i for i in off}
    po = np.array([where[(cols["scene"][j], int(cols["episode"][j]))] for j in on])
    both = cols["found"][po].astype(bool) & cols["found"][on].astype(bool)
    no_move = (cols["moves"][po] == 0) & (cols["moves"][on] == 0)
    return po, on, both & ~no_move


def row(name: str, diff: np.ndarray) -> str:
    if len(diff) < 2:
        return f"| {name} | {len(diff)} | - | - | - |"
    mean, lo, hi = results.mean_ci95(diff)
    return (
        f"| {name} | {len(diff)} | {mean:+.2f} [{lo:+.2f}, {hi:+.2f}] | "
        f"{np.mean(diff < 0):.0%} | {np.mean(diff > 0):.0%} |"
    )


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    cols = results.read_table(Path(args[0]) / "episodes.parquet")
    po, pn, move = move_pairs(cols)
    diff = (cols["actions"][pn] - cols["actions"][po]).astype(np.float64)
    print("| Move pairs | n | actions with - without | fewer | more |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for scene in sorted(set(cols["scene"][po])):
        print(row(scene, diff[move & (cols["scene"][po] == scene)]))
    top = cols["target_z_m"][po] > TOP_ABOVE_M
    print(row("on furniture tops", diff[move & top]))
    print(row("on the floor", diff[move & ~top]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
