"""Table II from the finished chunks of a run that is not finished yet (or was cut off).

    python experiments/table2_chunks.py results/table2

reads DIR/chunks/*.parquet (each checked against its checksum, as a resumed run reads them) and
prints ``jaxsearch.table2.format_table2`` of them, per scene the success and mean actions, and
the moves and steps of the found searches.  A finished run writes DIR/table2.md itself.
"""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from jaxsearch import results
from jaxsearch.table2 import format_table2, summarize_table2


def main(folder: str) -> int:
    files = sorted(Path(folder, "chunks").glob("*.parquet"))
    if not files:
        print(f"{folder}/chunks holds no chunk", file=sys.stderr)
        return 2
    parts = []
    for f in files:
        episodes = np.asarray(pq.read_table(f, columns=["episode"]).column(0))
        part = results.read_chunk(f, episodes)  # None (and why, on stderr) for a broken one
        if part is not None:
            parts.append(part)
    cols = results.concat_columns(parts)
    scenes = sorted(set(cols["scene"].tolist()))
    title = f"Table II from {len(parts)} chunks: {len(cols['episode']) // 2} placements"
    print(format_table2(summarize_table2(cols), f"{title} ({', '.join(scenes)})"))
    print("\n| scene | placements | success known / unknown | actions known / unknown |")
    print("| --- | --- | --- | --- |")
    for scene in scenes:
        c = summarize_table2({k: v[cols["scene"] == scene] for k, v in cols.items()})
        k, u = c["conditions"]["known"], c["conditions"]["unknown"]
        print(f"| {scene} | {k['episodes']} | {results.format_ci(k['success'], 100)} / "
              f"{results.format_ci(u['success'], 100)} | {results.format_ci(k['actions'])} / "
              f"{results.format_ci(u['actions'])} |")  # fmt: skip
    print("\n| boundaries | moves (found) | m per move (found) | found during the scan |")
    print("| --- | --- | --- | --- |")
    for kind in ("known", "unknown"):
        m = (cols["boundaries"] == kind) & cols["found"].astype(bool)
        moves = cols["moves"][m]
        per_move = cols["distance_m"][m].sum() / max(int(moves.sum()), 1)
        scan = cols["primary_scan_looks"][m]
        in_scan = int(((cols["actions"][m] <= scan) & (scan > 0)).sum())
        print(f"| {kind} | {moves.mean():.2f} | {per_move:.2f} | {in_scan} of {int(m.sum())} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "results/table2"))
