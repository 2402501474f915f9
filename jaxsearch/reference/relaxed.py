"""The NumPy oracle of :mod:`jaxsearch.sim.relaxed`'s "soft" relaxation: one abstract episode's
all-miss search in which every decision's quantities are mixed by the relaxed greedy weights
(:class:`jaxsearch.policies.RelaxedGreedy`), its bookkeeping following their argmax, in
float64.  ("straight_through" is the hard search in value: :func:`expected_outcome`.)"""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.reference.expected import outcome_of_looks
from jaxsearch.reference.search import ReferenceSearch, first_best

__all__ = ["soft_outcome"]


def _log(x):
    """log where x > 1e-30, else -1e30 (the relaxed policy's safe log)."""
    x = np.asarray(x, np.float64)
    return np.where(x > 1e-30, np.log(np.where(x > 1e-30, x, 1.0)), -1e30)


def _softmax(z):
    z = np.asarray(z, np.float64)
    e = np.exp(z - z.max())
    return e / e.sum()


def soft_outcome(
    search: ReferenceSearch,
    start_position: int,
    target_index: int,
    target_yaw: float,
    temperature: float,
) -> dict:
    """The soft relaxed outcome of one episode (known boundaries, attention off): the dict of
    :func:`jaxsearch.reference.expected.outcome_of_looks` over the relaxed looks, with the
    decision logs ``views``, ``positions`` and the number of ``moves``.

    Each iteration (at most 2 x max_actions, until max_actions looks) mixes, by the weights
    softmax(log E(f) / T) over views, softmax(log score_j / T) over reachable positions and
    g = sigmoid((log theta_move - log max cover) / T) (0 right after a move), the belief after
    the look and the one before it, the look's time and the travel, and the truth's detection;
    the look's probability of finding the target is (1 - g) x the mixed truth, added to the
    look that follows.  Position, pan/tilt and the logs follow the argmax decisions."""
    prm, cfg, t = search.params, search.config, float(temperature)
    k_max = cfg.max_actions
    n = len(search.centers)
    p_out = float(prm.p_out)
    p = np.full(n, (1.0 - p_out) / n)
    pos, pan, tilt = int(start_position), 0.0, 0.0
    time_s = distance = 0.0
    just_moved, moves = False, 0
    look_b, times, dists, views, positions = [], [], [], [], []
    truth = [
        [search.true_b(j, v, target_index, target_yaw) for v in range(len(search.angles))]
        for j in range(len(search.cams))
    ]
    theta, speed = float(prm.theta_move), float(prm.speed_m_per_s)
    for _ in range(2 * k_max):
        if len(views) >= k_max:
            break
        costs = search.look_costs(pan, tilt)
        utility = (search.b[pos] @ p) / costs
        w_view = _softmax(_log(utility) / t)
        score = search.union @ p
        travel = search.travel[pos]
        if bool(prm.move_by_cost):
            score = score / (travel / speed + float(prm.look_time_s))
        reachable = np.isfinite(travel) & (np.arange(len(travel)) != pos)
        cover = (search.inside[pos] @ p).max()
        can = (not just_moved) and reachable.any()
        g = 1.0 / (1.0 + math.exp(-(_log(theta) - _log(cover)) / t)) if can else 0.0
        w_pos = np.zeros(len(travel))
        if reachable.any():
            w_pos[reachable] = _softmax(_log(score[reachable]) / t)
        b_mix = w_view @ search.b[pos]
        miss = p * (1.0 - b_mix)
        norm = p_out + miss.sum()
        dist = w_pos @ np.where(np.isfinite(travel), travel, 0.0)
        q = (1.0 - g) * float(w_view @ np.asarray(truth[pos]))
        if len(look_b) == len(views):
            look_b.append(0.0)
        look_b[-1] = look_b[-1] + q - look_b[-1] * q
        p = g * p + (1.0 - g) * miss / norm
        p_out = g * p_out + (1.0 - g) * p_out / norm
        time_s = g * (time_s + dist / speed) + (1.0 - g) * (time_s + w_view @ costs)
        distance = g * (distance + dist) + (1.0 - g) * distance
        move = can and cover < theta
        if move:
            pos = first_best(np.where(reachable, score, -np.inf))
            moves += 1
        else:
            view = first_best(utility)
            pan, tilt = search.angles[view]
            views.append(view)
            positions.append(pos)
            times.append(time_s)
            dists.append(distance)
        just_moved = move
    look_b = look_b[: len(views)]
    return {
        **outcome_of_looks(look_b, times, dists, k_max),
        "views": views,
        "positions": positions,
        "moves": moves,
    }
