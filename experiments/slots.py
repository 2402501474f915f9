"""Streamed slots against a fixed batch: 4096 episodes through S slots, looks per second.

    python experiments/slots.py                              # this tree
    git worktree add /tmp/old b0211a5 && PYTHONPATH=/tmp/old python experiments/slots.py

With S = 4096 every episode has its own slot (a fixed batch); with S = 1024 a finished slot
takes the next episode (``episode.run_stream``).  Run it with PYTHONPATH on a tree before
streaming (b0211a5, where S = episode_chunk were sequential fixed batches) for the comparison.
"""

import sys
import time

import jax
import numpy as np

from jaxsearch import episode
from jaxsearch.config import Params, StaticConfig
from jaxsearch.world import load_world


def rate(scene: str, slots: int, num: int = 4096) -> float:
    config = StaticConfig(episode_chunk=slots)
    world = load_world(scene, config)
    jax.block_until_ready(episode.run_episodes(jax.random.PRNGKey(0), world, config, Params(), num))
    t0 = time.perf_counter()
    res = episode.run_episodes(jax.random.PRNGKey(1), world, config, Params(), num)
    jax.block_until_ready(res)
    return float(np.asarray(res.actions).sum()) / (time.perf_counter() - t0)


def main() -> int:
    for scene in ("room", "office"):
        for slots in (1024, 4096):
            print(f"{scene} slots {slots}: {rate(scene, slots):.0f} looks/s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
