"""GPU correctness check: jaxsearch on the accelerator vs the NumPy reference, same draws.

    python experiments/gpu_check.py --episodes 200

Runs ``run_episodes`` on the default JAX device and replays every episode in the NumPy reference
(on the host); prints how many episodes took identical action sequences and outcomes, and checks
that nothing is NaN/inf.
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

from jaxsearch import episode
from jaxsearch.config import Params, StaticConfig
from jaxsearch.reference import ReferenceSearch
from jaxsearch.world import load_world


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="room")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    config, params = StaticConfig(max_actions=40), Params()
    world = load_world(a.scene, config)
    key = jax.random.PRNGKey(a.seed)
    res = {
        k: np.asarray(v)
        for k, v in vars(episode.run_episodes(key, world, config, params, a.episodes)).items()
    }
    draws = jax.tree.map(np.asarray, episode.draw_episodes(key, world, config, params, a.episodes))
    ref = ReferenceSearch(world, config, params)
    same = 0
    for i in range(a.episodes):
        out = ref.replay(draws, i)
        k = res["actions"][i]
        same += (
            out.views == res["view_log"][i][:k].tolist()
            and out.positions == res["position_log"][i][:k].tolist()
            and out.found == bool(res["found"][i])
        )
    finite = all(np.isfinite(res[k]).all() for k in ("time_s", "distance_m", "final_p_out"))
    print(
        f"device {jax.devices()[0]}: {same}/{a.episodes} episodes identical to the reference; "
        f"finite={finite}"
    )
    return 0 if same == a.episodes and finite else 1


if __name__ == "__main__":
    sys.exit(main())
