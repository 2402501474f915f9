"""Which view-table layout and score tile are fastest, by scene and batch, on this machine: the
measurements behind ``ExecOptions``' "auto" scoring (``jaxsearch.sim.scoring_options``).

    python experiments/scoring_rule.py --json benchmarks/scoring-rule-cpu.json

For each scene (default: the built-in room, office and floor and a generated 10 x 10 m room,
all at 100 mm voxels) it times the NumPy reference (one episode at a time) and then
``sim.run_episodes`` for every batch x layout x tile (a first call that compiles, then a second
with a new key: run time only), all in one process, and prints looks/s as a ratio to the
reference, the fastest setting of each (scene, batch), and what "auto" picks there
(``--table-from FILE`` prints that table again from a saved ``--json``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import jax
import numpy as np


def _timed(sim, key, world, config, params, batch, options):
    """(first call s, second call s, second result) of ``run_episodes``."""
    t0 = time.perf_counter()
    jax.block_until_ready(sim.run_episodes(key, world, config, params, batch, 0, options))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    k = jax.random.fold_in(key, 1)
    res = jax.block_until_ready(sim.run_episodes(k, world, config, params, batch, 0, options))
    return first, time.perf_counter() - t0, res


def auto_choice(positions: int, batch: int) -> tuple[str, int]:
    """(layout, tile) that "auto" picks on this backend for an abstract run of ``batch``
    episodes over ``positions`` candidate positions whose dense tables fit their limit: dense
    tables at every batch (a layout that followed the batch or the slots would change a run's
    bits with ``--chunk``), the tile by the batch (:func:`jaxsearch.planner.score_tile`)."""
    from jaxsearch import planner
    from jaxsearch.config import ExecOptions

    return "dense", planner.score_tile(ExecOptions(slots=batch), batch, positions)


def print_table(rows: list[dict]) -> None:
    """The fastest setting of each (scene, batch), what "auto" picks there, and the dense /
    tile-128 setting that was the default before "auto"."""
    print('\n| scene | A | P | batch | fastest | "auto" | former default (dense, 128) |')
    print("| --- | ---: | ---: | ---: | --- | --- | ---: |")
    keys = dict.fromkeys((r["scene"], r["batch"]) for r in rows)
    for scene, batch in keys:
        group = [r for r in rows if r["scene"] == scene and r["batch"] == batch]
        best = max(group, key=lambda r: r["ratio"])
        layout, tile = auto_choice(best["positions"], batch)
        auto = [r for r in group if r["layout"] == layout and r["tile"] == tile]
        auto_s = f"{layout} / {tile}: {auto[0]['ratio']:.2f}x" if auto else f"{layout} / {tile}: -"
        base = [r for r in group if r["layout"] == "dense" and r["tile"] == min(128, batch)]
        base_s = f"{base[0]['ratio']:.2f}x" if base and batch >= 128 else "-"
        fastest = f"{best['layout']} / {best['tile']}: {best['ratio']:.2f}x"
        print(f"| {scene} | {best['admissible']} | {best['positions']} | {batch} | {fastest} | "
              f"{auto_s} | {base_s} |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["room", "office", "floor", "random:1:10x10"])
    ap.add_argument("--voxel-mm", type=float, default=100.0)
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--layouts", nargs="+", default=["dense", "sparse"])
    ap.add_argument("--tiles", type=int, nargs="+", default=[8, 32, 128])
    ap.add_argument("--reference-episodes", type=int, default=60)
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--table-from", default=None, help="print the table of a saved --json file and exit"
    )
    a = ap.parse_args()
    if a.table_from:
        with open(a.table_from) as f:
            print_table(json.load(f)["rows"])
        return

    from jaxsearch import sim
    from jaxsearch.config import ExecOptions, Params, StaticConfig
    from jaxsearch.reference import ReferenceSearch
    from jaxsearch.scene_world import load_world

    config, params = StaticConfig(voxel_size_m=a.voxel_mm / 1000.0), Params()
    key = jax.random.PRNGKey(0)
    rows = []
    print(f"backend {jax.default_backend()}; looks/s as a ratio to the NumPy reference")
    for scene in a.scenes:
        world = load_world(scene, config)
        ref = ReferenceSearch(world, config, params)
        draws = jax.tree.map(np.asarray, sim.draw_episodes(key, world, config, params, 60))
        t0 = time.perf_counter()
        looks = sum(ref.replay(draws, i).actions for i in range(a.reference_episodes))
        ref_rate = looks / (time.perf_counter() - t0)
        print(f"{scene}: A={world.num_admissible} P={world.num_positions}, reference "
              f"{ref_rate:.0f} looks/s", flush=True)  # fmt: skip
        for batch, layout, tile in itertools.product(a.batches, a.layouts, a.tiles):
            if tile > batch:
                continue
            options = ExecOptions(slots=batch, score_tile=tile, view_layout=layout)
            first, run_s, res = _timed(sim, key, world, config, params, batch, options)
            rate = int(np.asarray(res.actions).sum()) / run_s
            row = {"scene": scene, "admissible": world.num_admissible,
                   "positions": world.num_positions, "batch": batch, "layout": layout,
                   "tile": tile, "looks_per_s": rate, "reference_looks_per_s": ref_rate,
                   "ratio": rate / ref_rate, "compile_s": max(first - run_s, 0.0)}  # fmt: skip
            rows.append(row)
            print(f"  batch {batch:5d} {layout:6s} tile {tile:4d}: {rate / ref_rate:5.2f}x "
                  f"(compile {row['compile_s']:.0f} s)", flush=True)  # fmt: skip
            if a.json:
                with open(a.json, "w") as f:
                    json.dump({"backend": jax.default_backend(), "rows": rows}, f, indent=1)
    print_table(rows)


if __name__ == "__main__":
    main()
