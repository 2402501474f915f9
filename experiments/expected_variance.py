"""How much the exact expectation (``jaxsearch run --expected``) narrows a Monte Carlo run's
intervals, at equal episode counts.

    python experiments/expected_variance.py                      # room, 100 mm, 20 x 200
    python experiments/expected_variance.py --scene office --voxel-mm 50 --json out.json

R independent runs (seeds 0 .. R-1) of N abstract episodes each; in every run, the hard
estimates (success = share found; mean actions and time over found searches) and the
variance-reduced ones (mean p_found; ratio estimators over p_found), the same placements.  It
reports, for each quantity, the mean 95% interval half-width of each estimator, the spread
(standard deviation) of each estimator over the R runs, and their ratios (expected / hard),
and the compute time of the expected searches against the hard ones, measured in the same run.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from jaxsearch import results, sim
from jaxsearch.config import Params, StaticConfig
from jaxsearch.scene_world import load_world


def _hard(res) -> dict[str, tuple[float, float, float]]:
    found = np.asarray(res.found, bool)
    return {
        "success": results.wilson_ci95(int(found.sum()), len(found)),
        "actions": results.mean_ci95(np.asarray(res.actions)[found]),
        "time_s": results.mean_ci95(np.asarray(res.time_s)[found]),
    }


def measure(scene: str, voxel_mm: float, episodes: int, runs: int, max_actions: int) -> dict:
    """The figures of the module docstring (a JSON-able dict)."""
    config = StaticConfig(voxel_size_m=voxel_mm / 1000.0, max_actions=max_actions)
    world = load_world(scene, config)
    params = Params()
    # compile both programs before timing
    key = sim.run_key(10_000)
    jax.block_until_ready(sim.run_episodes(key, world, config, params, episodes))
    jax.block_until_ready(sim.expected_outcomes(key, world, config, params, episodes))
    est = {"hard": [], "expected": []}
    seconds = {"hard": 0.0, "expected": 0.0}
    for seed in range(runs):
        key = sim.run_key(seed)
        t = time.perf_counter()
        res = jax.block_until_ready(sim.run_episodes(key, world, config, params, episodes))
        seconds["hard"] += time.perf_counter() - t
        t = time.perf_counter()
        ex = jax.block_until_ready(sim.expected_outcomes(key, world, config, params, episodes))
        seconds["expected"] += time.perf_counter() - t
        est["hard"].append(_hard(res))
        est["expected"].append(results.summarize_expected(results.expected_rows(ex)))
    out = {
        "scene": scene,
        "voxel_mm": voxel_mm,
        "episodes": episodes,
        "runs": runs,
        "max_actions": max_actions,
        "compute_ratio_expected_to_hard": seconds["expected"] / seconds["hard"],
        "quantities": {},
    }
    for q in ("success", "actions", "time_s"):
        row = {}
        for kind in ("hard", "expected"):
            cis = np.array([e[q] for e in est[kind]], np.float64)
            row[kind] = {
                "mean": float(cis[:, 0].mean()),
                "half_width": float(((cis[:, 2] - cis[:, 1]) / 2).mean()),
                "spread": float(cis[:, 0].std(ddof=1)),
            }
        row["half_width_ratio"] = row["expected"]["half_width"] / row["hard"]["half_width"]
        row["spread_ratio"] = row["expected"]["spread"] / row["hard"]["spread"]
        out["quantities"][q] = row
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="room")
    parser.add_argument("--voxel-mm", type=float, default=100.0)
    parser.add_argument("--episodes", type=int, default=200, help="episodes per run (N)")
    parser.add_argument("--runs", type=int, default=20, help="independent runs (R)")
    parser.add_argument("--max-actions", type=int, default=30)
    parser.add_argument("--json", default=None, help="write the figures here")
    a = parser.parse_args(argv)
    out = measure(a.scene, a.voxel_mm, a.episodes, a.runs, a.max_actions)
    print(
        f"{a.scene} at {a.voxel_mm:.0f} mm, {a.runs} runs of {a.episodes} episodes "
        f"({a.max_actions} actions); expected / hard compute: "
        f"{out['compute_ratio_expected_to_hard']:.2f}x"
    )
    print("| quantity | hard: mean, half-width, spread | expected: mean, half-width, spread "
          "| half-width ratio | spread ratio |")  # fmt: skip
    print("| --- | --- | --- | --- | --- |")
    for q, row in out["quantities"].items():
        h, e = row["hard"], row["expected"]
        print(
            f"| {q} | {h['mean']:.4g}, {h['half_width']:.3g}, {h['spread']:.3g} | "
            f"{e['mean']:.4g}, {e['half_width']:.3g}, {e['spread']:.3g} | "
            f"{row['half_width_ratio']:.2f} | {row['spread_ratio']:.2f} |"
        )
    if a.json:
        results.write_json(out, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
