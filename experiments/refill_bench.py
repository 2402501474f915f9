"""The stream's refill alone: a select over every belief row against scatters of the refilled rows.

    python experiments/refill_bench.py                        # 1024 x 17 329, 10% refilled
    python experiments/refill_bench.py --slots 16384 --voxels 44416 --rows 0 256   # a GPU

Times ``episode.refill_rows`` with each ``--rows`` (rows per scatter; 0: the select) inside a
``fori_loop`` of ``--iterations`` whose body also multiplies the beliefs by a constant, as the
search loop has other passes over them next to the refill, and prints milliseconds per
iteration beside the multiply alone.  The beliefs and the masks are random; each iteration
refills a fresh ``--fraction`` of the rows.  ``--json`` writes the records.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxsearch import episode, results

sys.path.insert(0, str(Path(__file__).parent))
from bench import machine  # noqa: E402
from floor import best_time  # noqa: E402


def ms_per_iteration(refill, p, masks, row, repeats: int = 3) -> float:
    """Best of ``repeats`` of the loop over ``masks`` (bool[I, S]), ms per iteration;
    ``refill`` None times the multiply alone."""

    def body(i, q):
        q = q if refill is None else refill(q, masks[i], row)
        return q * 1.0001

    loop = jax.jit(lambda q: jax.lax.fori_loop(0, masks.shape[0], body, q))
    return 1e3 * best_time(loop, p, repeats=repeats) / masks.shape[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--slots", type=int, default=1024)
    ap.add_argument("--voxels", type=int, default=17329, help="voxels per belief (the room's)")
    ap.add_argument("--fraction", type=float, default=0.1, help="rows refilled per iteration")
    ap.add_argument("--rows", nargs="+", type=int, default=[0, 8, 64, 256, 1024])
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if not 0 <= a.fraction <= 1:
        raise SystemExit(f"--fraction = {a.fraction}; allowed 0 to 1")
    if min(a.rows) < 0:
        raise SystemExit(f"--rows {a.rows}; allowed >= 0 (0: the select)")
    p = jax.random.uniform(jax.random.key(0), (a.slots, a.voxels))
    masks = jax.random.bernoulli(jax.random.key(1), a.fraction, (a.iterations, a.slots))
    row = jnp.full((a.voxels,), 1.0 / a.voxels, jnp.float32)
    alone = ms_per_iteration(None, p, masks, row)
    records = [{"rows_at_once": None, "name": "multiply alone", "ms": alone}]
    for rows in a.rows:
        ms = ms_per_iteration(
            lambda q, m, r, k=rows: episode.refill_rows(q, m, r, k), p, masks, row
        )
        name = "select over every row" if rows == 0 else f"scatters of {rows} rows"
        records.append({"rows_at_once": rows, "name": name, "ms": ms})
    print(f"machine: {machine()}; {a.slots} x {a.voxels} beliefs, {a.fraction:.0%} refilled")
    print("| refill | ms per iteration | over the multiply |\n| --- | ---: | ---: |")
    for r in records:
        print(f"| {r['name']} | {r['ms']:.2f} | {r['ms'] - alone:+.2f} |")
    if a.json:
        meta = {"slots": a.slots, "voxels": a.voxels, "fraction": a.fraction}
        results.write_json({"machine": machine(), **meta, "records": records}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
