"""NumPy references of the baseline policies (:mod:`jaxsearch.policies.baselines`): the same
decisions, one episode at a time, in float64, on a :class:`ReferenceSearch`'s tables (known
boundaries, attention off).  Greedy-cost's reference is :class:`ReferenceSearch` itself with
``Params.move_by_cost`` on."""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.reference.search import EpisodeOutcome, ReferenceSearch, first_best

__all__ = ["run_sweep"]


def run_sweep(
    search: ReferenceSearch, start_position: int, target_index: int, target_yaw: float, detect_u
) -> EpisodeOutcome:
    """One episode of the sweep policy with the given draws: at each position every view in
    index order, then a move to the nearest reachable position not looked from yet (the
    nearest other one once all have been); one decision per step, as the search loop."""
    prm, k_max = search.params, search.config.max_actions
    n, num_v, num_p = len(search.centers), len(search.angles), len(search.cams)
    p_out = float(prm.p_out)
    p = np.full(n, (1.0 - p_out) / n)
    pos, pan, tilt = int(start_position), 0.0, 0.0
    time_s = distance = 0.0
    moves, since, just_moved, found = 0, 0, False, False
    views: list[int] = []
    positions: list[int] = []
    times: list[float] = []
    dists: list[float] = []
    while len(views) < k_max:
        travel = search.travel[pos]
        other = [j for j in range(num_p) if j != pos and math.isfinite(travel[j])]
        if since >= num_v and not just_moved and other:
            pool = [j for j in other if j not in positions] or other
            score = np.full(num_p, -np.inf)
            score[pool] = -travel[pool]
            new = first_best(score)
            distance += travel[new]
            time_s += travel[new] / float(prm.speed_m_per_s)
            pos, moves, since, just_moved = new, moves + 1, 0, True
            continue
        view = since % num_v
        time_s += search.look_costs(pan, tilt)[view]
        pan, tilt = search.angles[view]
        times.append(time_s)
        dists.append(distance)
        if search.logged_look(pos, view, views, positions, detect_u, target_index, target_yaw):
            found = True
            break
        p, p_out = search.after_miss(p, p_out, pos, view)
        since, just_moved = since + 1, False
    return EpisodeOutcome(
        found, len(views), time_s, distance, moves, views, positions, p_out,
        look_time_s=times, look_distance_m=dists,
    )  # fmt: skip
