"""Two cells of policy studies paired by placement: for each policy, the placements found in
both, in one only, and the search time's paired difference (B - A).

    python experiments/paired_cells.py results/policies-rendered/episodes.parquet:mode=rendered \
        results/policies-rendered/episodes.parquet:mode=rendered-attention

Each cell is ``PATH[:column=value,...]``: the rows of an ``episodes.parquet`` (of
``experiments/policies.py``) whose columns hold those values.  Rows pair by scene, episode and
policy (the same placement: studies with the same seed and placement draw the same ones).
Prints a Markdown table per policy: pairs, found in both, found only in A, only in B, the mean
time difference over the pairs found in both with a normal 95% interval, the share of those
where B is slower, and the median difference.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import pyarrow.parquet as pq

KEY = ("scene", "episode", "policy")


def cell(spec: str) -> dict[tuple, dict]:
    """(scene, episode, policy) -> {found, time_s} of the rows a ``PATH[:col=value,...]`` picks."""
    path, _, where = spec.partition(":")
    wanted = dict(item.split("=", 1) for item in where.split(",") if item)
    table = pq.read_table(path).to_pydict()
    for col in (*KEY, "found", "time_s", *wanted):
        if col not in table:
            sys.exit(f"{spec}: no column {col!r}; columns: {', '.join(sorted(table))}")
    rows = {}
    for i in range(len(table["episode"])):
        if all(str(table[c][i]) == v for c, v in wanted.items()):
            rows[tuple(table[c][i] for c in KEY)] = {
                "found": bool(table["found"][i]), "time_s": float(table["time_s"][i])
            }  # fmt: skip
    if not rows:
        sys.exit(f"{spec}: no rows match")
    return rows


def compare(a: dict, b: dict) -> list[dict]:
    """One record per policy over the placements both cells hold."""
    out = []
    for policy in sorted({k[2] for k in a.keys() & b.keys()}):
        keys = sorted(k for k in a.keys() & b.keys() if k[2] == policy)
        fa = np.array([a[k]["found"] for k in keys])
        fb = np.array([b[k]["found"] for k in keys])
        both = fa & fb
        d = np.array([b[k]["time_s"] - a[k]["time_s"] for k in keys])[both]
        half = 1.96 * d.std(ddof=1) / math.sqrt(d.size) if d.size > 1 else float("nan")
        out.append({
            "policy": policy, "pairs": len(keys), "both": int(both.sum()),
            "only_a": int((fa & ~fb).sum()), "only_b": int((fb & ~fa).sum()),
            "time_diff_s": [float(d.mean()), float(d.mean() - half), float(d.mean() + half)]
            if d.size else None,
            "b_slower": float(np.mean(d > 0)) if d.size else None,
            "median_diff_s": float(np.median(d)) if d.size else None,
        })  # fmt: skip
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="PATH[:column=value,...]")
    ap.add_argument("b", help="PATH[:column=value,...]")
    args = ap.parse_args(argv)
    records = compare(cell(args.a), cell(args.b))
    if not records:
        sys.exit("the two cells share no placement (scene, episode, policy)")
    print(f"A = {args.a}\nB = {args.b}\n")
    print("| policy | pairs | found in both | only A | only B | time B - A (s) | B slower | "
          "median B - A (s) |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: | --- | ---: | ---: |")
    for r in records:
        if r["time_diff_s"] is None:
            diff, slower, median = "-", "-", "-"
        else:
            m, lo, hi = r["time_diff_s"]
            diff = f"{m:+.1f} [{lo:+.1f}, {hi:+.1f}]"
            slower, median = f"{r['b_slower']:.1%}", f"{r['median_diff_s']:+.1f}"
        print(f"| {r['policy']} | {r['pairs']} | {r['both']} | {r['only_a']} | {r['only_b']} | "
              f"{diff} | {slower} | {median} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
