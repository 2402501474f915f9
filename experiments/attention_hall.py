"""Paired study: does attention cut the actions when the target is far and salient?

    python experiments/attention_hall.py --placements 32 --kappa 5 20 50 --json out.json
    python experiments/attention_hall.py --scenes office1 office2 --placements 512

In the built-in ``hall`` scene (6.5 x 3 m) the target sits on the far table, facing the near
end, 4 - 5 m from the robot's start (beyond the recognizer's 3 m, within the stereo camera's
5 m).  Every placement is searched in rendered mode with attention off and on (the same draws),
for each kappa.  Prints, per kappa, the mean actions and time of both conditions and the share
of placements where attention needed fewer / more actions; ``--json`` writes the per-episode
numbers, the seed and the command.

``--scenes`` runs the same comparison on other scenes with uniformly random placements
(``RenderedSearch.run`` with one key for both conditions, so the draws are paired), over the
episodes found in both conditions; No-Move episodes must be identical in the two.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import numpy as np

from jaxsearch import sim
from jaxsearch.calibration import rendered_params
from jaxsearch.config import AttentionParams, ExecOptions, StaticConfig
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import resolve
from jaxsearch.scenes.procedural import hall_far_placements


def random_placements(a) -> int:
    """The paired comparison on scenes with random placements."""
    from jaxsearch.scenes import load

    print(
        "| scene | kappa | found off | found on | actions off | actions on | fewer | more "
        "| NM same |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    base = rendered_params()
    key = jax.random.PRNGKey(a.seed)
    for name in a.scenes:
        config = StaticConfig(max_actions=a.max_actions)
        options = ExecOptions(slots=min(512, a.placements))
        search = RenderedSearch(load(name), config, options=options)
        off = search.run(key, base, a.placements)
        a0, f0, m0 = (np.asarray(getattr(off, k)) for k in ("actions", "found", "moved"))
        for kappa in a.kappa:
            prm = base.replace(attention=AttentionParams(enabled=True, kappa=kappa))
            on = search.run(key, prm, a.placements)
            a1, f1 = np.asarray(on.actions), np.asarray(on.found)
            both = f0 & f1
            nm = both & ~m0
            print(
                f"| {name} | {kappa:g} | {f0.mean():.3f} | {f1.mean():.3f} | "
                f"{a0[both].mean():.2f} | {a1[both].mean():.2f} | {(a1 < a0)[both].mean():.0%} | "
                f"{(a1 > a0)[both].mean():.0%} | {np.mean(a1[nm] == a0[nm]):.0%} |"
            )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--placements", type=int, default=32)
    ap.add_argument("--kappa", type=float, nargs="+", default=[20.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-actions", type=int, default=30, help="(default 30; offices: use 60)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--scenes", nargs="+", default=None, help="random placements in these")
    a = ap.parse_args(argv)
    if a.scenes:
        return random_placements(a)
    config = StaticConfig(max_actions=a.max_actions)
    search = RenderedSearch(
        resolve("hall"), config, options=ExecOptions(slots=min(64, a.placements))
    )
    rng = np.random.default_rng(a.seed)
    base = rendered_params()
    start, target, yaw = hall_far_placements(search.world, search.candidates, rng, a.placements)
    draws = sim.placement_draws(
        jax.random.PRNGKey(a.seed), search.world, config, base, start, target, yaw
    )
    off = search.run_draws(draws, base)
    rows = {
        "off": {k: np.asarray(getattr(off, k)).tolist() for k in ("actions", "time_s", "found")}
    }
    print("| kappa | actions off | actions on | time off (min) | time on (min) | fewer | more |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for kappa in a.kappa:
        prm = base.replace(attention=AttentionParams(enabled=True, kappa=kappa))
        on = search.run_draws(draws, prm)
        a0, a1 = np.asarray(off.actions), np.asarray(on.actions)
        t0, t1 = np.asarray(off.time_s) / 60, np.asarray(on.time_s) / 60
        rows[f"kappa={kappa:g}"] = {
            k: np.asarray(getattr(on, k)).tolist() for k in ("actions", "time_s", "found")
        }
        print(
            f"| {kappa:g} | {a0.mean():.2f} | {a1.mean():.2f} | {t0.mean():.2f} | {t1.mean():.2f}"
            f" | {(a1 < a0).mean():.0%} | {(a1 > a0).mean():.0%} |"
        )
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "command": "python experiments/attention_hall.py " + " ".join(argv or sys.argv[1:]),
            "seed": a.seed,
            "placements": a.placements,
            "start_position": start.tolist(),
            "target_index": target.tolist(),
            "target_yaw": yaw.tolist(),
            "episodes": rows,
        }
        a.json.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
