"""A non-myopic policy: the next look chosen by the best sequence of the next H looks.

After a miss the belief is a deterministic function of the look (eq. (2)), so a sequence of
looks from the current position has an exact chance of finding the target, sum_j d_j s_j (d_j
the detection probability of look j under the belief after the misses before it, s_j the chance
that all of them missed), and an exact time, the looks' costs with the slews between them.
:class:`Lookahead` scores a sequence by that chance per second, E(f)'s ratio over H looks, and
searches the sequences of length H by beam search of width W; it looks with the first view of
the best one.  With H = 1 the score of a look is E(f) = P_Psi(f) / t(f) and the choice greedy's
(tested bit for bit with W = 1).  Whether and where to move are greedy's
(:class:`~jaxsearch.policies.greedy.Greedy`): the sequences are of looks at the current
position.  With ``moves`` (``--policy lookahead-moves``) the sequences may also start with a
move: for each reachable other position, the move (its travel time, no chance of finding)
followed by the best H - 1 looks there by the same beam search; the robot moves when the best
such sequence scores more than the best H looks here (beyond the tie tolerance), to the
position of the best (the lowest index among near-ties), and never right after a move.  Moves
start only from where the robot stands, the only place whose travel the robot knows with
unknown boundaries.  It reads the view tables (``needs_tables``); the search loops call
:meth:`Lookahead.decide_batch`, the same decisions with the work of the episodes at one position
grouped.  Its NumPy reference is
:class:`jaxsearch.reference.policies.ReferenceLookahead`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxsearch import planner, sensor
from jaxsearch.boundaries import travel_row
from jaxsearch.config import ConfigError, ExecOptions, Params, StaticConfig, view_angles
from jaxsearch.planner import Scores
from jaxsearch.policies.greedy import Greedy
from jaxsearch.types import Action, EpisodeState
from jaxsearch.world import World

__all__ = ["Lookahead", "best_k", "sequence_values"]

_HI = jax.lax.Precision.HIGHEST


def best_k(value: jax.Array, k: int) -> jax.Array:
    """i32[k]: the indices of the k best values, each the lowest index among those within
    :data:`jaxsearch.planner.TIE_RTOL` of the best left (``first_best``'s rule, k times): the
    same sequences whether their scores, equal in exact arithmetic (the same looks in another
    order), come out a few ulps apart in float32 or float64."""

    def pick(left, _):
        i = planner.first_best(left)
        return left.at[i].set(-jnp.inf), i

    return jax.lax.scan(pick, value, None, length=k)[1]


def sequence_values(found: jax.Array, time_s: jax.Array) -> jax.Array:
    """A sequence's score: its chance of finding the target (f32[...]) per second of its
    looks (f32[...], s)."""
    return found / time_s


@dataclasses.dataclass(frozen=True)
class Lookahead:
    """Beam search over the next ``horizon`` (H, 1..8) looks with ``width`` (W, 1..64) beams;
    see the module docstring.  Beams are kept by :func:`best_k` (near-ties to the lower index)
    and, of the final sequences within :data:`jaxsearch.planner.TIE_RTOL` of the best, the
    lowest first view wins (so float32 and float64 agree where two sequences score the same in
    exact arithmetic).
    Cost per decision: H x W x V belief scores of A voxels, and with ``moves`` P times
    (H - 1) x W x V more."""

    horizon: int = 3
    width: int = 8
    moves: bool = False
    needs_tables = True

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 8):
            raise ConfigError(f"Lookahead.horizon = {self.horizon!r}; allowed 1..8")
        if not (isinstance(self.width, int) and 1 <= self.width <= 64):
            raise ConfigError(f"Lookahead.width = {self.width!r}; allowed 1..64")
        if self.moves is not True and self.moves is not False:
            raise ConfigError(f"Lookahead.moves = {self.moves!r}; allowed True or False")
        if self.moves and self.horizon < 2:
            raise ConfigError(
                "Lookahead.horizon = 1 with moves: a move alone finds nothing; allowed 2..8"
            )

    @property
    def name(self) -> str:
        base = (
            "lookahead"
            if (self.horizon, self.width) == (3, 8)
            else (f"lookahead-h{self.horizon}-w{self.width}")
        )
        return base + ("-moves" if self.moves else "")

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
        tables: planner.Tables | None = None,
    ) -> Action:
        """The action for one episode (unbatched ``state`` and ``scores``)."""
        if tables is None:
            raise ValueError("Lookahead.decide needs the view tables (tables=)")
        b = tables.b_position(state.position)[:, : state.p.shape[-1]]  # V, A
        return self._decide_with(state, scores, b, world, config, params, tables)

    def decide_batch(
        self,
        states: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
        tables: planner.Tables,
        options: ExecOptions,
    ) -> Action:
        """The actions of a batch (leading axis E on ``states`` and ``scores``; finished
        episodes get a look with view 0): :meth:`decide`'s for each episode, each tile of
        unfinished episodes that share a position (the loop's scoring tiles,
        :func:`jaxsearch.planner.tile_layout`) searched against that position's table read
        once, so that a depth's beams are scored by one (T W x A) @ (A x V) product instead of
        a table gathered per episode.  The tiles are decided one after another (a sequential
        map whose cond skips empty tiles): deciding 4, 16 or all 46 of a 4096-episode step's
        tiles at once (vmapped) ran 0.39-0.73x as fast on an H100
        (`benchmarks/h100-2026-12-22-lookahead-tiles.json`: `experiments/bench_policies.py
        --scene office --voxel-mm 50 --batch 4096 --policies greedy --lookahead 3x8 2x4
        --decide-tiles 4 16 46` at 6409860, where the option still was)."""
        num_e, num_a = states.p.shape[0], states.p.shape[-1]
        tile = planner.score_tile(options, num_e, tables.num_positions)
        rows, where = planner.tile_layout(states.position, ~states.done, tables.num_positions, tile)
        blank = Action(
            move=jnp.zeros((tile,), bool),
            position=jnp.zeros((tile,), jnp.int32),
            view=jnp.zeros((tile,), jnp.int32),
        )

        def one(t):
            def search():
                lanes = jax.tree.map(lambda x: x.at[rows[t]].get(mode="clip"), (states, scores))
                b = tables.b_position(where[t])[:, :num_a]
                decide = lambda st, sc: self._decide_with(  # noqa: E731
                    st, sc, b, world, config, params, tables
                )
                return jax.vmap(decide)(*lanes)

            return jax.lax.cond(where[t] >= 0, search, lambda: blank)

        acts = jax.lax.map(one, jnp.arange(where.shape[0]))
        back = lambda x: jnp.zeros((num_e + 1,), x.dtype).at[rows.ravel()].set(x.ravel())  # noqa: E731
        return jax.tree.map(lambda x: back(x)[:num_e], acts)

    def _decide_with(self, state, scores, b, world, config, params, tables) -> Action:
        """:meth:`decide` for one episode given its position's detection table ``b``
        (f32[V, A])."""
        greedy = Greedy().decide(state, scores, world, config, params)
        cost0 = planner.look_costs(state.pan, state.tilt, config, params)
        here, view = self.best_sequence(state, scores.detect, scores.mass, b, cost0, self.horizon,
                                        config, params)  # fmt: skip
        if not self.moves:
            return Action(move=greedy.move, position=greedy.position, view=view)
        travel = sensor.travel_time(travel_row(state, world), params)  # P; inf: unreachable
        mass = jnp.sum(state.p)

        def after_move(pos, t):
            b_there = tables.b_position(pos)[:, : state.p.shape[-1]]
            detect = jnp.matmul(b_there, state.p, precision=_HI)
            return self.best_sequence(state, detect, mass, b_there, cost0 + t, self.horizon - 1,
                                      config, params)[0]  # fmt: skip

        positions = jnp.arange(travel.shape[0])
        ok = jnp.isfinite(travel) & (positions != state.position)
        values = jax.vmap(after_move)(positions, jnp.where(ok, travel, 0.0))
        values = jnp.where(ok, values, -jnp.inf)
        where = planner.first_best(values)
        better = values[where] > here + planner.TIE_RTOL * jnp.abs(here)
        move = ~state.just_moved & jnp.any(ok) & better
        return Action(move=move, position=where.astype(jnp.int32), view=view)

    def best_sequence(self, state, detect, mass, b, cost0, horizon, config, params):
        """(f32[] value, i32[] first view) of the best sequence of ``horizon`` looks with
        detection table ``b`` (f32[V, A]) from the state's belief, whose first looks find with
        ``detect`` (f32[V], P_Psi of each view), ``mass`` the belief's sum, and cost ``cost0``
        (f32[V], s: the slews from the current pan and tilt, and any time spent before them)."""
        num_v = detect.shape[-1]
        angles = view_angles(config, params)
        slew = jax.vmap(lambda a: planner.look_costs(a[0], a[1], config, params))(angles)  # V, V
        # depth 1: exactly greedy's utilities (the scores' P_Psi over the look costs)
        found = detect
        time_s = cost0
        value = planner.view_utilities(found, time_s)
        if horizon == 1:
            first = planner.first_best(value)
            return value[first], first
        norm = state.p_out + mass - detect  # each look's chance of missing
        k = min(self.width, num_v)
        keep = best_k(value, k)
        beams = {
            "p": state.p[None] * (1.0 - b[keep]) / norm[keep][:, None],
            "p_out": state.p_out / norm[keep],
            "survival": norm[keep],
            "found": found[keep],
            "time": time_s[keep],
            "first": keep,
            "last": keep,
        }
        for _ in range(horizon - 1):
            detect = jnp.matmul(beams["p"], b.T, precision=_HI)  # beams, V
            mass = jnp.sum(beams["p"], axis=-1)
            found = beams["found"][:, None] + beams["survival"][:, None] * detect
            time_s = beams["time"][:, None] + slew[beams["last"]]
            value = sequence_values(found, time_s).ravel()
            k = min(self.width, value.shape[0])
            flat = best_k(value, k)
            w, v = flat // num_v, flat % num_v
            miss = beams["p_out"][w] + mass[w] - detect[w, v]
            beams = {
                "p": beams["p"][w] * (1.0 - b[v]) / miss[:, None],
                "p_out": beams["p_out"][w] / miss,
                "survival": beams["survival"][w] * miss,
                "found": found[w, v],
                "time": time_s[w, v],
                "first": beams["first"][w],
                "last": v,
            }
        value = sequence_values(beams["found"], beams["time"])
        best = jnp.max(value)
        tied = value >= best - planner.TIE_RTOL * jnp.abs(best)  # first_best's tie rule
        return best, jnp.min(jnp.where(tied, beams["first"], num_v)).astype(jnp.int32)
