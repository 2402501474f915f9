"""Two parameter sets compared in the hard simulator on the same held-out placements: the
outcome of each and the paired differences, with 95% intervals (what ``jaxsearch tune``
reports; :mod:`jaxsearch.tuning`)."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from jaxsearch import results, sim
from jaxsearch.config import DEFAULT_OPTIONS, ExecOptions, Params, StaticConfig
from jaxsearch.world import World

__all__ = ["evaluate", "format_evaluation"]


def evaluate(
    world: World,
    config: StaticConfig,
    candidates: dict[str, Params],
    *,
    episodes: int,
    seed: int,
    options: ExecOptions = DEFAULT_OPTIONS,
) -> dict[str, Any]:
    """The hard simulator's outcome of each parameter set in ``candidates`` (name -> Params)
    on the same ``episodes`` placements of ``seed``, and the paired differences of each against
    the first: success, and the mean actions and time (s) of every search (a miss counted at the
    end of its budget), with 95% intervals."""
    key = jax.random.PRNGKey(seed)
    runs = {
        name: sim.run_episodes(key, world, config, prm, episodes, 0, options)
        for name, prm in candidates.items()
    }
    base_name = next(iter(runs))
    base = runs[base_name]
    out: dict[str, Any] = {"episodes": episodes, "seed": seed, "baseline": base_name, "sets": {}}
    for name, res in runs.items():
        if not np.array_equal(np.asarray(res.target_index), np.asarray(base.target_index)):
            raise AssertionError("evaluate: the parameter sets saw different placements")
        found = np.asarray(res.found, np.float64)
        row = {
            "success": results.wilson_ci95(int(found.sum()), len(found)),
            "actions": results.mean_ci95(np.asarray(res.actions, np.float64)),
            "time_s": results.mean_ci95(np.asarray(res.time_s, np.float64)),
        }
        if name != base_name:
            for metric, x, y in (
                ("success", found, np.asarray(base.found, np.float64)),
                ("actions", np.asarray(res.actions), np.asarray(base.actions)),
                ("time_s", np.asarray(res.time_s), np.asarray(base.time_s)),
            ):
                row[f"{metric}_diff"] = results.mean_ci95(
                    np.asarray(x, np.float64) - np.asarray(y, np.float64)
                )
        out["sets"][name] = row
    return out


def format_evaluation(ev: dict[str, Any]) -> str:
    """A Markdown table of :func:`evaluate`'s result."""
    ci = results.format_ci
    lines = [
        f"held-out placements: {ev['episodes']} (seed {ev['seed']}), hard simulator; "
        f"differences paired against {ev['baseline']}",
        "",
        "| params | success (%) | mean actions | mean time (s) | success diff (pts) "
        "| actions diff | time diff (s) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in ev["sets"].items():
        diffs = [
            ci(r[k], scale) if k in r else "-"
            for k, scale in (("success_diff", 100.0), ("actions_diff", 1.0), ("time_s_diff", 1.0))
        ]
        lines.append(
            f"| {name} | {ci(r['success'], 100.0)} | {ci(r['actions'])} | {ci(r['time_s'])} | "
            + " | ".join(diffs)
            + " |"
        )
    return "\n".join(lines)
