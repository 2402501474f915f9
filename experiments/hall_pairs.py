"""The hall's paired far-target placements, seed by seed, under each saliency rule: how often
attention needs fewer / more actions, and the mean actions of both conditions.

    python experiments/hall_pairs.py --seeds 1 2 3 4 5 6 7 8 --placements 12 --rules max product

Each seed draws ``--placements`` placements with ``hall_far_placements`` (the far table, as
``tests/test_attention_episodes.py`` does) and searches each with attention off and on from the
same draws (30-action budget, the calibrated rendered profile).  The numbers quoted in that
test's docstring come from this script.
"""

from __future__ import annotations

import argparse

import jax
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 9)))
    ap.add_argument("--placements", type=int, default=12)
    ap.add_argument("--rules", nargs="+", default=["max", "product"])
    a = ap.parse_args()

    from jaxsearch import sim
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import AttentionParams, ExecOptions, StaticConfig
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import resolve
    from jaxsearch.scenes.procedural import hall_far_placements

    params = rendered_params()
    on_params = params.replace(attention=AttentionParams(enabled=True))
    print("| rule | seed | actions off | actions on | fewer | more | found on |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for rule in a.rules:
        config = StaticConfig(max_actions=30, saliency_rule=rule)
        hall = RenderedSearch(resolve("hall"), config, options=ExecOptions(slots=16))
        fewer = more = 0
        for seed in a.seeds:
            rng = np.random.default_rng(seed)
            start, target, yaw = hall_far_placements(hall.world, hall.candidates, rng, a.placements)
            draws = sim.placement_draws(
                jax.random.key(seed), hall.world, config, params, start, target, yaw
            )
            off = np.asarray(hall.run_draws(draws, params).actions)
            res = hall.run_draws(draws, on_params)
            on = np.asarray(res.actions)
            fewer, more = fewer + int((on < off).sum()), more + int((on > off).sum())
            print(
                f"| {rule} | {seed} | {off.mean():.2f} | {on.mean():.2f} | {(on < off).sum()} "
                f"| {(on > off).sum()} | {np.asarray(res.found).mean():.2f} |",
                flush=True,
            )
        print(f"| {rule} | all | | | {fewer} | {more} | |")


if __name__ == "__main__":
    main()
