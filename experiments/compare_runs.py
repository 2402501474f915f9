"""Compare two ``jaxsearch run`` results episode by episode.

    python experiments/compare_runs.py A.parquet B.parquet [--json FILE]

Both runs must hold the same episodes (the same seed and episode indices).  An episode is the
same in both when every decision column is equal: found, actions, moves, moved, time_s,
distance_m and the start and target draws (time and distance are sums of the chosen views' and
moves' costs, so equal decisions give equal values); final_p_out, which depends on the scoring's
rounding, is compared within ``--p-out-rtol``.  Prints the count of identical episodes and the
first differences; writes them with ``--json``.  For checking that a scoring kernel, precision or
device count takes the same decisions as another.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from jaxsearch import results

DECISIONS = (
    "found",
    "actions",
    "moves",
    "moved",
    "time_s",
    "distance_m",
    "start_position",
    "target_voxel_i",
    "target_voxel_j",
    "target_voxel_k",
    "target_yaw_rad",
)


def compare(a: dict[str, np.ndarray], b: dict[str, np.ndarray], p_out_rtol: float) -> dict:
    """The episodes of tables ``a`` and ``b`` (results.read_table columns) that differ."""
    for name, cols in (("first", a), ("second", b)):
        missing = [c for c in ("episode", "final_p_out", *DECISIONS) if c not in cols]
        if missing:
            raise ValueError(f"the {name} table lacks the columns {missing}")
    order_a, order_b = np.argsort(a["episode"]), np.argsort(b["episode"])
    if not np.array_equal(a["episode"][order_a], b["episode"][order_b]):
        raise ValueError(
            f"the runs hold different episodes ({len(order_a)} and {len(order_b)} rows)"
        )
    differs = np.zeros(len(order_a), bool)
    columns = {}
    for name in DECISIONS:
        bad = a[name][order_a] != b[name][order_b]
        columns[name] = int(bad.sum())
        differs |= bad
    pa, pb = a["final_p_out"][order_a], b["final_p_out"][order_b]
    bad = ~np.isclose(pa, pb, rtol=p_out_rtol, atol=0.0)
    columns["final_p_out"] = int(bad.sum())
    differs |= bad
    episodes = a["episode"][order_a][differs]
    return {
        "episodes": int(len(order_a)),
        "identical": int((~differs).sum()),
        "differing_episodes": [int(e) for e in episodes[:100]],
        "differing_by_column": columns,
        "found": [int(a["found"].sum()), int(b["found"].sum())],
        "actions": [int(a["actions"].sum()), int(b["actions"].sum())],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    ap.add_argument("--p-out-rtol", type=float, default=1e-4)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    try:
        rec = compare(results.read_table(a.first), results.read_table(a.second), a.p_out_rtol)
    except (ValueError, OSError) as exc:
        print(f"compare_runs: {exc}", file=sys.stderr)
        return 2
    rec = {"first": str(a.first), "second": str(a.second), **rec}
    print(
        f"{rec['identical']} of {rec['episodes']} episodes identical; found "
        f"{rec['found'][0]} / {rec['found'][1]}, actions {rec['actions'][0]} / {rec['actions'][1]}"
    )
    if rec["identical"] < rec["episodes"]:
        print(f"differing columns: {rec['differing_by_column']}")
        print(f"first differing episodes: {rec['differing_episodes'][:10]}")
    if a.json:
        results.write_json(rec, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
