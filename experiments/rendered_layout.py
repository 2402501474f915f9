"""The scoring's share of the table1 job, by view-table layout: the job's 12 placements per
scene searched with the abstract observer (no frames) at 12 slots, dense and compact tables,
tile 8 and 32, timed after a first call that compiles, all in one process.

    python experiments/rendered_layout.py [--scenes office3 office1]

The evidence behind ``jaxsearch.rendered.rendered_options`` (compact tables in rendered mode
on a CPU); BENCHMARKS.md quotes it.
"""

from __future__ import annotations

import argparse
import time

import jax.numpy as jnp
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["office3", "office1"])
    ap.add_argument("--episodes", type=int, default=12)
    a = ap.parse_args()

    from jaxsearch import sim
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import ExecOptions, StaticConfig
    from jaxsearch.params import canonical_params
    from jaxsearch.policies import GREEDY
    from jaxsearch.recognizer import TARGET_EDGE_M
    from jaxsearch.scene_world import voxelize
    from jaxsearch.scenes import load
    from jaxsearch.table1 import scene_key
    from jaxsearch.world import target_clearance

    config = StaticConfig(max_actions=60)
    params = canonical_params(rendered_params())
    ids = jnp.arange(a.episodes, dtype=jnp.int32)
    for scene in a.scenes:
        world = voxelize(load(scene), config)
        fits = target_clearance(world, TARGET_EDGE_M / 2)
        candidates = jnp.asarray(np.nonzero(fits)[0], jnp.int32)
        key = scene_key(0, scene)
        for layout in ("dense", "sparse"):
            for tile in (8, 32):
                options = ExecOptions(slots=a.episodes, view_layout=layout, score_tile=tile)
                tables = sim.view_tables(world, config, params, options)

                args = (key, world, tables, params, ids, config, options, GREEDY, candidates)
                np.asarray(sim.run_with_tables(*args).actions)  # compiles
                t0 = time.perf_counter()
                looks = np.asarray(sim.run_with_tables(*args).actions).sum()
                print(f"{scene} {layout:6s} tile {tile:2d}: {time.perf_counter() - t0:.2f} s "
                      f"({looks} looks)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
