"""Table I runs side by side (a setting and its ablations): one row per results folder.

    python experiments/table1_compare.py results/table1-paperlike results/ablate-* [--first 50]

``--first N`` keeps placements 0 .. N-1 of every scene, so that a large run and smaller
ablations of the same seed compare on the same placements (placement i of a scene depends only
on the seed, the scene and i).  Prints Markdown (:func:`jaxsearch.paired.format_comparison`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from jaxsearch import paired, results
from jaxsearch.table1 import describe_variant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--first", type=int, default=None, help="placements 0..N-1 of each scene")
    a = ap.parse_args()
    summaries = {}
    for folder in a.folders:
        cols = results.read_table(folder / "episodes.parquet")
        run = json.loads((folder / "summary.json").read_text())["run"]
        if a.first is not None:
            keep = cols["placement"] < a.first
            cols = {k: v[keep] for k, v in cols.items()}
        n = len(set(zip(cols["scene"], cols["placement"], strict=True)))
        name = f"{folder.name}: {n} placements, {describe_variant(run)}"
        summaries[name] = paired.summarize_paired(cols)
    print(paired.format_comparison(summaries))


if __name__ == "__main__":
    main()
