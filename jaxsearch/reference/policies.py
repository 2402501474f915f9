"""NumPy references of the baseline policies (:mod:`jaxsearch.policies.baselines`): the same
decisions, one episode at a time, in float64, on a :class:`ReferenceSearch`'s tables (known
boundaries, attention off).  Greedy-cost's reference is :class:`ReferenceSearch` itself with
``Params.move_by_cost`` on."""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.reference.search import EpisodeOutcome, ReferenceSearch, first_best

__all__ = ["ReferenceLookahead", "run_decisions", "run_random", "run_sweep"]


def run_decisions(
    search: ReferenceSearch,
    start_position: int,
    target_index: int,
    target_yaw: float,
    detect_u,
    choose,
) -> EpisodeOutcome:
    """One episode, one decision per step as the search loop takes them: ``choose(episode)``
    gives ("move", position) or ("look", view) from the episode so far (a dict: p, pos,
    just_moved, since (looks since arriving), looks, moves, positions (looked from), travel
    (from pos)); moves add the travel, looks their cost and eq. (2) after a miss."""
    prm, k_max = search.params, search.config.max_actions
    n = len(search.centers)
    p_out = float(prm.p_out)
    ep = {
        "p": np.full(n, (1.0 - p_out) / n), "pos": int(start_position), "just_moved": False,
        "since": 0, "moves": 0, "positions": [],
    }  # fmt: skip
    pan, tilt, time_s, distance, found = 0.0, 0.0, 0.0, 0.0, False
    views: list[int] = []
    times: list[float] = []
    dists: list[float] = []
    while len(views) < k_max:
        ep.update(looks=len(views), travel=search.travel[ep["pos"]])
        kind, choice = choose(ep)
        if kind == "move":
            distance += ep["travel"][choice]
            time_s += ep["travel"][choice] / float(prm.speed_m_per_s)
            ep.update(pos=choice, moves=ep["moves"] + 1, since=0, just_moved=True)
            continue
        time_s += search.look_costs(pan, tilt)[choice]
        pan, tilt = search.angles[choice]
        times.append(time_s)
        dists.append(distance)
        pos = ep["pos"]
        if search.logged_look(
            pos, choice, views, ep["positions"], detect_u, target_index, target_yaw
        ):
            found = True
            break
        ep["p"], p_out = search.after_miss(ep["p"], p_out, pos, choice)
        ep.update(since=ep["since"] + 1, just_moved=False)
    return EpisodeOutcome(
        found, len(views), time_s, distance, ep["moves"], views, ep["positions"], p_out,
        look_time_s=times, look_distance_m=dists,
    )  # fmt: skip


def _others(ep) -> list[int]:
    """The reachable positions other than the current one."""
    travel = ep["travel"]
    return [j for j in range(len(travel)) if j != ep["pos"] and math.isfinite(travel[j])]


def run_sweep(
    search: ReferenceSearch, start_position: int, target_index: int, target_yaw: float, detect_u
) -> EpisodeOutcome:
    """One episode of the sweep policy with the given draws: at each position every view in
    index order, then a move to the nearest reachable position not looked from yet (the
    nearest other one once all have been)."""
    num_v = len(search.angles)

    def choose(ep):
        other = _others(ep)
        if ep["since"] >= num_v and not ep["just_moved"] and other:
            pool = [j for j in other if j not in ep["positions"]] or other
            score = np.full(len(ep["travel"]), -np.inf)
            score[pool] = -ep["travel"][pool]
            return "move", first_best(score)
        return "look", ep["since"] % num_v

    return run_decisions(search, start_position, target_index, target_yaw, detect_u, choose)


def run_random(
    search: ReferenceSearch,
    start_position: int,
    target_index: int,
    target_yaw: float,
    detect_u,
    policy_u,
) -> EpisodeOutcome:
    """One episode of the random policy with the given draws (``policy_u``: the episode's
    ``Draws.policy_u``, row d for decision d): a uniformly random view per look, moves by
    greedy's Theta_move rule to a uniformly random other reachable position (the products
    with the uniforms in float32, as the JAX policy)."""
    num_v = len(search.angles)
    u_all = np.asarray(policy_u, np.float32)

    def choose(ep):
        u = u_all[min(ep["looks"] + ep["moves"], len(u_all) - 1)]
        other = _others(ep)
        if not ep["just_moved"] and other and search.must_move(ep["p"], ep["pos"]):
            rank = min(int(np.floor(u[1] * np.float32(len(other)))), len(other) - 1)
            return "move", other[rank]
        return "look", min(int(np.floor(u[0] * np.float32(num_v))), num_v - 1)

    return run_decisions(search, start_position, target_index, target_yaw, detect_u, choose)


def best_k(values: np.ndarray, k: int) -> list[int]:
    """The indices of the k best values, each the lowest index among those within 1e-5
    (relative) of the best left: first_best, k times."""
    left = np.array(values, np.float64)
    out = []
    for _ in range(min(k, len(left))):
        i = first_best(left)
        out.append(i)
        left[i] = -np.inf
    return out


class ReferenceLookahead(ReferenceSearch):
    """The lookahead policy (:class:`jaxsearch.policies.Lookahead`) on a
    :class:`ReferenceSearch`'s tables: each look the first view of the best sequence of
    ``horizon`` looks by beam search of ``width`` (float64; ties to the lower index among
    near-ties, as the JAX policy); greedy's moves, or with ``moves`` a move when a move and the
    best ``horizon`` - 1 looks after it score more than the best looks here."""

    def __init__(self, search: ReferenceSearch, horizon: int, width: int, moves: bool = False):
        self.__dict__.update(search.__dict__)  # the tables, not rebuilt
        self.horizon, self.width, self.moves = horizon, width, moves

    def where_to_look(self, p: np.ndarray, pos: int, pan: float, tilt: float) -> int:
        b = self.b[pos]
        return self.best_sequence(p, b, b @ p, self.look_costs(pan, tilt), self.horizon)[1]

    def next_move(self, p: np.ndarray, pos: int, pan: float, tilt: float) -> int:
        if not self.moves:
            return super().next_move(p, pos, pan, tilt)
        cost0 = self.look_costs(pan, tilt)
        here = self.best_sequence(p, self.b[pos], self.b[pos] @ p, cost0, self.horizon)[0]
        values = np.full(len(self.cams), -np.inf)
        speed = float(self.params.speed_m_per_s)
        for j in range(len(self.cams)):
            if j != pos and np.isfinite(self.travel[pos, j]):
                t = self.travel[pos, j] / speed
                b = self.b[j]
                values[j] = self.best_sequence(p, b, b @ p, cost0 + t, self.horizon - 1)[0]
        if not np.isfinite(values.max()):
            return -1
        j = first_best(values)
        return j if values[j] > here + 1e-5 * abs(here) else -1

    def best_sequence(self, p, b, detect, cost0, horizon) -> tuple[float, int]:
        """(value, first view) of the best sequence of ``horizon`` looks with table ``b`` from
        belief ``p``, its first looks finding with ``detect`` at cost ``cost0``."""
        num_v = len(self.angles)
        value = detect / cost0
        if horizon == 1:
            first = first_best(value)
            return float(value[first]), first
        p_out = 1.0 - p.sum()
        slew = np.stack([self.look_costs(*a) for a in self.angles])
        keep = best_k(value, self.width)
        beams = []
        for v in keep:
            miss = p_out + p.sum() - detect[v]
            beams.append({
                "p": p * (1.0 - b[v]) / miss, "p_out": p_out / miss, "survival": miss,
                "found": detect[v], "time": cost0[v], "first": int(v), "last": int(v),
            })  # fmt: skip
        for _ in range(horizon - 1):
            cands = []
            for w, beam in enumerate(beams):
                det = b @ beam["p"]
                for v in range(num_v):
                    found = beam["found"] + beam["survival"] * det[v]
                    time_s = beam["time"] + slew[beam["last"]][v]
                    cands.append((found / time_s, w * num_v + v, w, v, det[v], found, time_s))
            new = []
            for i in best_k(np.array([c[0] for c in cands]), self.width):
                _, _, w, v, det_v, found, time_s = cands[i]
                beam = beams[w]
                miss = beam["p_out"] + beam["p"].sum() - det_v
                new.append({
                    "p": beam["p"] * (1.0 - b[v]) / miss, "p_out": beam["p_out"] / miss,
                    "survival": beam["survival"] * miss, "found": found, "time": time_s,
                    "first": beam["first"], "last": v,
                })  # fmt: skip
            beams = new
        value = np.array([bm["found"] / bm["time"] for bm in beams])
        tied = value >= value.max() - 1e-5 * abs(value.max())
        return float(value.max()), min(bm["first"] for bm, t in zip(beams, tied, strict=True) if t)
