"""How much an incremental ("delta") scoring could save: view footprints and moves per look.

    python experiments/footprints.py --scenes room office --episodes 1024 --json fp.json

After a failed look at view v, eq. (2) changes the belief only on v's footprint F (b > 0), so
every score could be updated by a product over F alone instead of rescoring every voxel.  This
prints, per scene, what that product would cost against the full one:

* L: footprint size |F| (voxels), mean and max over all (position, view) pairs;
* R: the score rows (detect and cover of any view at any position, union of any position) that
  overlap F, i.e. the rows one look's update must touch;
* R x L against the full (2 V + P) x A of a decision, mean and with static shapes (max R x max L,
  what a batched jitted update must pad to);
* moves per look in ``--episodes`` default episodes: a delta kept for the current position only
  must rescore fully after every move.
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

from jaxsearch import episode, results
from jaxsearch.config import Params, StaticConfig
from jaxsearch.world import load_world


def footprint_stats(blocks: np.ndarray, num_views: int) -> dict:
    """Footprint statistics of dense view blocks f32[P, 2 V + P + 1, A] (``planner.ViewTables``)."""
    num_p, width, num_a = blocks.shape
    v = num_views
    detect = blocks[:, :v].reshape(num_p * v, num_a)
    rows = np.concatenate(
        [detect, blocks[:, v : 2 * v].reshape(num_p * v, num_a), blocks[0, 2 * v : 2 * v + num_p]]
    )
    nonzero = rows > 0
    sizes, touched = [], []
    for k in range(num_p * v):
        foot = detect[k] > 0
        if foot.any():
            sizes.append(int(foot.sum()))
            touched.append(int(nonzero[:, foot].any(axis=1).sum()))
    sizes, touched = np.array(sizes), np.array(touched)
    full = width * num_a
    return {
        "views": num_p * v,
        "footprint_mean": float(sizes.mean()),
        "footprint_max": int(sizes.max()),
        "rows_mean": float(touched.mean()),
        "rows_max": int(touched.max()),
        "delta_over_full_mean": float((sizes * touched).mean() / full),
        "delta_over_full_static": float(sizes.max() * touched.max() / full),
        "full_multiply_adds": int(full),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["room", "office"])
    ap.add_argument("--episodes", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the figures here")
    a = ap.parse_args(argv)
    records = []
    config = StaticConfig(view_layout="dense")
    for name in a.scenes:
        world = load_world(name, config)
        tables = episode.view_tables(world, config, Params())
        stats = footprint_stats(np.asarray(tables.blocks), tables.num_views)
        res = episode.run_episodes(jax.random.key(a.seed), world, config, Params(), a.episodes)
        looks, moves = int(np.asarray(res.actions).sum()), int(np.asarray(res.moves).sum())
        records.append(
            {
                "scene": name,
                "admissible": world.num_admissible,
                **stats,
                "looks": looks,
                "moves": moves,
            }
        )
        if a.json:
            results.write_json({"episodes": a.episodes, "records": records}, a.json)
        print(
            f"{name}: A {world.num_admissible}, {stats['views']} (position, view) pairs; "
            f"footprint mean {stats['footprint_mean']:.0f} max {stats['footprint_max']}; "
            f"rows touched mean {stats['rows_mean']:.0f} max {stats['rows_max']}; "
            f"delta / full multiply-adds: mean {stats['delta_over_full_mean']:.3f}, "
            f"static shapes {stats['delta_over_full_static']:.3f}; "
            f"looks per move {looks / max(moves, 1):.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
