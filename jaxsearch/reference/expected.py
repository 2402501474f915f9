"""The NumPy oracle of :mod:`jaxsearch.sim.expected`: one abstract episode's exact outcome
distribution over its detection draws, in float64."""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.reference.search import ReferenceSearch

__all__ = ["expected_outcome", "outcome_of_looks"]


def expected_outcome(search: ReferenceSearch, start_position, target_index, target_yaw) -> dict:
    """The exact outcome distribution of one abstract episode (``jaxsearch.sim.expected``),
    in float64: the search in which every look misses, the truth's b of each of its looks, and
    from them P(found within look k) (``found_by``, K = max_actions values), ``p_found`` and the
    expected looks, time (s) and distance (m) of the searches that find the target."""
    k_max = search.config.max_actions
    out = search.run_episode(start_position, target_index, target_yaw, np.full(k_max, 2.0))
    b = [
        search.true_b(p, v, target_index, target_yaw)
        for p, v in zip(out.positions, out.views, strict=True)
    ]
    return {**outcome_of_looks(b, out.look_time_s, out.look_distance_m, k_max), "outcome": out}


def outcome_of_looks(b, times, dists, k_max: int) -> dict:
    """The outcome distribution of a search from its looks' detection probabilities ``b``,
    the times (s) and distances (m) at which they end (one value per look taken) and the
    budget ``k_max``: ``look_b``, ``found_by`` (K values), ``p_found`` and the expected looks,
    time and distance given found and over every outcome (a miss counted at its last look)."""
    b = list(b)
    found_by, at, missed = [], [], 1.0
    for bk in b + [0.0] * (k_max - len(b)):
        at.append(missed * bk)
        missed *= 1.0 - bk
        found_by.append(1.0 - missed)
    p_found = found_by[-1]

    def given_found(values):  # values: one per look; at: K values, 0 past the last look
        if p_found <= 0:
            return math.nan
        return sum(a * v for a, v in zip(at, values, strict=False)) / p_found

    def over_all(values):  # a search that misses ends with its last look
        found = sum(a * v for a, v in zip(at, values, strict=False))
        return found + (1.0 - p_found) * (values[-1] if len(values) else 0.0)

    looks = list(range(1, len(b) + 1))
    return {
        "look_b": b,
        "found_by": np.array(found_by),
        "p_found": p_found,
        "actions": given_found(looks),
        "time_s": given_found(times),
        "distance_m": given_found(dists),
        "all_actions": over_all(looks),
        "all_time_s": over_all(list(times)),
        "all_distance_m": over_all(list(dists)),
    }
