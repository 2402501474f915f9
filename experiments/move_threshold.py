"""Why are our Move searches longer than the paper's?  The planner alone, in abstract mode.

    python experiments/move_threshold.py --episodes 1000

In the three built-in offices, abstract episodes (the truth is the calibrated detection
profile, so no renderer or recognizer is involved) with the rendered profile of Table I, for
each move threshold theta_move and candidate-position lattice spacing, and for action budgets
60 and 120.  Prints, per setting, the success rate, the share of found searches that moved, and
the mean / median number of actions and of moves of the found Move searches.  The random
draws are the same in every setting of a scene (seed 0).
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

from jaxsearch import sim
from jaxsearch.calibration import rendered_params
from jaxsearch.config import StaticConfig
from jaxsearch.scene_world import load_world


def run_setting(scene: str, episodes: int, theta: float, spacing: float, budget: int) -> dict:
    config = StaticConfig(max_actions=budget, position_spacing_m=spacing)
    world = load_world(scene, config)
    params = rendered_params(theta_move=theta)
    res = sim.run_episodes(jax.random.PRNGKey(0), world, config, params, episodes)
    found = np.asarray(res.found)
    moved = found & np.asarray(res.moved)
    actions, moves = np.asarray(res.actions)[moved], np.asarray(res.moves)[moved]
    return {
        "scene": scene,
        "theta_move": theta,
        "spacing_m": spacing,
        "budget": budget,
        "positions": world.num_positions,
        "success": found.mean(),
        "move_share": moved.sum() / max(found.sum(), 1),
        "m_actions": actions.mean(),
        "m_median": np.median(actions),
        "m_moves": moves.mean(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--scenes", nargs="+", default=["office1", "office2", "office3"])
    ap.add_argument("--thetas", nargs="+", type=float, default=[0.05, 0.02, 0.01, 0.005])
    ap.add_argument("--spacings", nargs="+", type=float, default=[1.0, 0.5])
    ap.add_argument("--budgets", nargs="+", type=int, default=[60, 120])
    a = ap.parse_args(argv)
    print(
        "| scene | theta_move | spacing m | budget | positions | success | Move share "
        "| Move actions mean / median | moves per Move search |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for scene in a.scenes:
        for spacing in a.spacings:
            for budget in a.budgets:
                for theta in a.thetas:
                    r = run_setting(scene, a.episodes, theta, spacing, budget)
                    print(
                        f"| {scene} | {theta:g} | {spacing:g} | {budget} | {r['positions']} "
                        f"| {r['success']:.1%} | {r['move_share']:.1%} "
                        f"| {r['m_actions']:.1f} / {r['m_median']:.0f} | {r['m_moves']:.1f} |",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
