"""Controlled Table I runs: one knob changed at a time against the default.

    python experiments/table1_sweep.py --episodes 250 --out results/table1-sweep
    python experiments/table1_sweep.py --episodes 4 --out /tmp/sweep --variants base theta0.02

Each variant is a full paired run (``jaxsearch.table1.run_table1``, resumable) in OUT/<variant>;
``OUT/sweep.md`` compares them: success, Move-search actions and moves in each condition, and
the paired shares of fewer / more actions with attention. The variants isolate the choices that
could make our Move searches longer than the paper's: the action budget, the move threshold
theta_move, the candidate-position lattice, and the saliency gain kappa.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from jaxsearch import paired, results
from jaxsearch.table1 import run_table1

VARIANTS: dict[str, dict] = {
    "base": {},
    "budget120": {"max_actions": 120},
    "theta0.02": {"theta_move": 0.02},
    "theta0.01": {"theta_move": 0.01},
    "spacing0.5": {"position_spacing_m": 0.5},
    "kappa5": {"kappa": 5.0},
    "kappa50": {"kappa": 50.0},
}


def describe(cols: dict[str, np.ndarray]) -> dict[str, float]:
    """Per-condition success and Move-search means, and the paired shares, of one run."""
    row: dict[str, float] = {}
    for name, on in (("off", False), ("on", True)):
        sel = cols["attention"].astype(bool) == on
        found = sel & cols["found"].astype(bool)
        move = found & cols["moved"].astype(bool)
        row[f"success_{name}"] = float(found.sum() / max(sel.sum(), 1))
        row[f"m_actions_{name}"] = float(cols["actions"][move].mean()) if move.any() else np.nan
        row[f"m_median_{name}"] = float(np.median(cols["actions"][move])) if move.any() else np.nan
        row[f"m_moves_{name}"] = float(cols["moves"][move].mean()) if move.any() else np.nan
        row[f"m_share_{name}"] = float(move.sum() / max(found.sum(), 1))
    p = paired.pairs(cols)
    both = p["found_off"].astype(bool) & p["found_on"].astype(bool)
    d = p["actions_on"][both] - p["actions_off"][both]
    row["pairs"] = int(both.sum())
    row["fewer"] = float((d < 0).mean()) if both.any() else np.nan
    row["more"] = float((d > 0).mean()) if both.any() else np.nan
    return row


def format_sweep(rows: dict[str, dict[str, float]]) -> str:
    head = (
        "| variant | success off / on | Move share off / on | Move actions off / on "
        "| Move median off / on | moves per Move search off / on | pairs | fewer | more |"
    )
    lines = [head, "| --- " + "| ---: " * 8 + "|"]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['success_off']:.1%} / {r['success_on']:.1%} "
            f"| {r['m_share_off']:.1%} / {r['m_share_on']:.1%} "
            f"| {r['m_actions_off']:.2f} / {r['m_actions_on']:.2f} "
            f"| {r['m_median_off']:.0f} / {r['m_median_on']:.0f} "
            f"| {r['m_moves_off']:.2f} / {r['m_moves_on']:.2f} "
            f"| {r['pairs']} | {r['fewer']:.1%} | {r['more']:.1%} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--episodes", type=int, default=250, help="placements per scene")
    ap.add_argument("--out", type=Path, default=Path("results/table1-sweep"))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--scenes", nargs="+", default=["office1", "office2", "office3"])
    ap.add_argument("--chunk", type=int, default=250)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    rows = {}
    for name in a.variants:
        run_table1(
            a.out / name,
            a.episodes,
            tuple(a.scenes),
            seed=a.seed,
            chunk=a.chunk,
            resume=True,
            progress=not a.quiet,
            placement="findable",  # the sweep's results (results/table1-sweep) were run with it
            **VARIANTS[name],
        )
        rows[name] = describe(results.read_table(a.out / name / "episodes.parquet"))
        print(f"{name}: {rows[name]}", flush=True)
    table = format_sweep(rows)
    print(table)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "sweep.md").write_text(
        f"{a.episodes} placements x {len(a.scenes)} scenes per variant, seed {a.seed}\n\n{table}\n"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
