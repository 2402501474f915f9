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
position.  It reads the view tables (``needs_tables``); its NumPy reference is
:func:`jaxsearch.reference.policies.run_lookahead`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxsearch import planner
from jaxsearch.config import ConfigError, Params, StaticConfig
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
    Cost per decision: H x W x V belief scores of A voxels."""

    horizon: int = 3
    width: int = 8
    needs_tables = True

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 8):
            raise ConfigError(f"Lookahead.horizon = {self.horizon!r}; allowed 1..8")
        if not (isinstance(self.width, int) and 1 <= self.width <= 64):
            raise ConfigError(f"Lookahead.width = {self.width!r}; allowed 1..64")

    @property
    def name(self) -> str:
        return (
            "lookahead"
            if (self.horizon, self.width) == (3, 8)
            else (f"lookahead-h{self.horizon}-w{self.width}")
        )

    def decide(
        self,
        state: EpisodeState,
        scores: Scores,
        world: World,
        config: StaticConfig,
        params: Params,
        tables: planner.Tables | None = None,
    ) -> Action:
        greedy = Greedy().decide(state, scores, world, config, params)
        if tables is None:
            raise ValueError("Lookahead.decide needs the view tables (tables=)")
        view = self.first_view(state, scores, tables, config, params)
        return Action(move=greedy.move, position=greedy.position, view=view)

    def first_view(self, state, scores, tables, config, params) -> jax.Array:
        """i32[]: the first view of the best sequence of H looks from the current position."""
        num_v = scores.detect.shape[-1]
        b = tables.b_position(state.position)[:, : state.p.shape[-1]]  # V, A
        angles = jnp.asarray(config.view_angles())
        slew = jax.vmap(lambda a: planner.look_costs(a[0], a[1], config, params))(angles)  # V, V
        cost0 = planner.look_costs(state.pan, state.tilt, config, params)
        # depth 1: exactly greedy's utilities (the scores' P_Psi over the look costs)
        found = scores.detect
        time_s = cost0
        value = planner.view_utilities(found, time_s)
        if self.horizon == 1:
            return planner.first_best(value)
        mass = scores.mass
        norm = state.p_out + mass - scores.detect  # each look's chance of missing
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
        for _ in range(self.horizon - 1):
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
        return jnp.min(jnp.where(tied, beams["first"], num_v)).astype(jnp.int32)
