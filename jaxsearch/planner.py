"""Where to look, where to move, and travel distance along free space.

Visibility from a position does not depend on the belief, so the detection function of every view
at every position is tabulated once (:mod:`jaxsearch.viewtables`).  A decision then scores every
view at the belief's position and every position's union of influence ranges
(:func:`score_episodes`: a gather of the belief at the voxels each view can see, or one product
with a dense block, plus one (P x A) product for the unions).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsearch import sensor, tile_kernel
from jaxsearch.config import DEFAULT_OPTIONS, ConfigError, ExecOptions, Params, StaticConfig
from jaxsearch.params import view_angles
from jaxsearch.viewtables import (  # noqa: F401  (re-exported: the planner's table API)
    SparseViewTables,
    ViewTables,
    build_sparse_view_tables,
    build_view_tables,
    camera_positions,
    view_detection,
)

Tables = ViewTables | SparseViewTables


class Scores(NamedTuple):
    """Everything the planner reads off a belief at its position.

    detect: f32[..., V] P_Psi(f) = sum_i p_i b_i (eq. 1) of each view at the current position;
    cover: f32[..., V] sum over Psi_f of p; union: f32[..., P] sum of p over the union of
    influence ranges at each position; mass: f32[...] sum_i p_i (all voxels; 1 - p_out up to
    rounding).  A miss of view f then normalizes by p_out + mass - detect[f] (eq. 2).
    """

    detect: jax.Array
    cover: jax.Array
    union: jax.Array
    mass: jax.Array


_HI = jax.lax.Precision.HIGHEST
_ALGORITHMS = {"highest": _HI, "bf16x3": jax.lax.DotAlgorithmPreset.BF16_BF16_F32_X3}


def check_score_precision(precision: str) -> None:
    """Raise ConfigError unless ExecOptions.score_precision ``precision`` runs on the default
    backend (the tensor-core splits exist only on a GPU)."""
    backend = jax.default_backend()
    if precision != "highest" and backend != "gpu":
        raise ConfigError(
            f"ExecOptions.score_precision = {precision!r} needs a GPU (the default backend is "
            f"{backend!r}); allowed here: 'highest'"
        )


def check_score_kernel(kernel: str) -> None:
    """Raise ConfigError unless ExecOptions.score_kernel ``kernel`` runs on the default backend
    (the compiled Pallas kernel is Triton's, GPU only; its interpreter runs anywhere)."""
    backend = jax.default_backend()
    if kernel == "pallas" and backend != "gpu":
        raise ConfigError(
            f"ExecOptions.score_kernel = 'pallas' needs a GPU (the default backend is "
            f"{backend!r}); allowed here: 'xla' or 'pallas_interpret' (slow, for tests)"
        )


def pad_voxels(tables: ViewTables, width: int) -> ViewTables:
    """Dense tables with the voxel axis padded with zeros to ``width`` >= A voxels (a padding
    voxel is in no view, no influence range and no union, and holds no probability)."""
    extra = width - tables.blocks.shape[-1]
    if extra < 0:
        raise ValueError(f"width {width} is below the tables' {tables.blocks.shape[-1]} voxels")
    blocks = jnp.pad(tables.blocks, ((0, 0), (0, 0), (0, extra)))
    return ViewTables(blocks=blocks, num_positions=tables.num_positions, num_views=tables.num_views)


def _tile_scores(
    tables: Tables, p: jax.Array, rows: jax.Array, position: jax.Array, precision: str = "highest"
) -> jax.Array:
    """Scores of the beliefs p[rows] (p: f32[E, A]; rows: i32[T], clipped into range) at one
    position i32[], as f32[T, 2 V + P + 1]: detect, cover and union masses and sum(p) side by
    side.

    Sparse tables gather each belief at the position's stored voxels and sum row by row (each
    row belongs to one view); dense tables take one product with the position's block (whose
    last row of ones gives sum(p)).  Sparse tables take the union masses as one product with the
    (P x A) union indicator, and sum(p) as a sum.  The products with the tables run in
    ``precision`` (a ExecOptions.score_precision).
    """
    alg = _ALGORITHMS[precision]
    v = tables.num_views
    beliefs = p.at[rows].get(mode="clip")  # T, A
    if not isinstance(tables, SparseViewTables):
        block = jax.lax.dynamic_index_in_dim(tables.blocks, position, keepdims=False)
        return jnp.matmul(beliefs, block.T, precision=alg)  # the last row of ones gives sum(p)
    idx = jax.lax.dynamic_index_in_dim(tables.index, position, keepdims=False)  # R, W
    val = jax.lax.dynamic_index_in_dim(tables.value, position, keepdims=False)
    row_view = jax.lax.dynamic_index_in_dim(tables.row_view, position, keepdims=False)
    # beliefs as columns (A, T): each stored voxel then gathers T contiguous floats
    columns = beliefs.T
    got = jnp.take(columns, idx.ravel(), axis=0, mode="clip").reshape(idx.shape + (-1,))
    hot = (row_view[:, None] == jnp.arange(v)).astype(p.dtype)  # R, V
    detect = jnp.matmul(jnp.einsum("rwt,rw->tr", got, val, precision=_HI), hot, precision=_HI)
    inside = jnp.sum(jnp.where((val > 0)[..., None], got, 0.0), axis=1).T
    cover = jnp.matmul(inside, hot, precision=_HI)
    union = jnp.matmul(beliefs, tables.union_mask.T, precision=alg)
    mass = jnp.sum(beliefs, axis=-1, keepdims=True)
    return jnp.concatenate([detect, cover, union, mass], axis=-1)


def _split(tables: Tables, rows: jax.Array) -> Scores:
    v, u = tables.num_views, 2 * tables.num_views + tables.num_positions
    return Scores(
        detect=rows[..., :v],
        cover=rows[..., v : 2 * v],
        union=rows[..., 2 * v : u],
        mass=rows[..., u],
    )


def score_position(tables: Tables, position: jax.Array, p: jax.Array) -> Scores:
    """Scores of one belief p: f32[A] at one position (full f32 precision)."""
    return _split(tables, _tile_scores(tables, p[None], jnp.zeros((1,), jnp.int32), position)[0])


def tile_layout(
    position: jax.Array, active: jax.Array, num_positions: int, tile: int
) -> tuple[jax.Array, jax.Array]:
    """Pack the active episodes into tiles of ``tile`` (static) episodes that share a position.

    Episodes are sorted by position (stably); each position's episodes fill ``ceil(n / tile)``
    consecutive tiles.  There are ``ceil(E / tile) + P`` tiles, enough for any assignment.

    Args:
        position: i32[E] each episode's position; active: bool[E].
    Returns:
        (tile_rows i32[N_t, tile]: the episode index in each lane, E in unused lanes;
        tile_position i32[N_t]: each tile's position, -1 for an empty tile).
    """
    num_e = position.shape[0]
    num_p = num_positions
    num_tiles = -(-num_e // tile) + num_p
    group = jnp.where(active, position, num_p).astype(jnp.int32)
    order = jnp.argsort(group, stable=True)
    sorted_group = group[order]
    counts = jnp.zeros(num_p + 1, jnp.int32).at[group].add(1)[:num_p]
    tiles_per = (counts + tile - 1) // tile
    first_tile = jnp.cumsum(tiles_per) - tiles_per
    first_rank = jnp.cumsum(counts) - counts
    live = sorted_group < num_p
    g = jnp.minimum(sorted_group, num_p - 1)
    rank = jnp.arange(num_e) - first_rank[g]
    tile_idx = jnp.where(live, first_tile[g] + rank // tile, num_tiles)
    lane = rank % tile
    tile_rows = (
        jnp.full((num_tiles, tile), num_e, jnp.int32).at[tile_idx, lane].set(order, mode="drop")
    )
    tile_position = jnp.full((num_tiles,), -1, jnp.int32).at[tile_idx].set(g, mode="drop")
    return tile_rows, tile_position


CPU_TILE_SMALL, CPU_TILE_LARGE = 8, 32
"""The "auto" score tiles of XLA's scoring on a CPU (:func:`score_tile`)."""
CPU_TILE_SMALL_BELOW = 16
"""Batches below this many episodes per candidate position take :data:`CPU_TILE_SMALL`."""
GPU_TILE = 128


def score_tile(options: ExecOptions, num_episodes: int, num_positions: int) -> int:
    """The episodes per scoring tile of a batch of ``num_episodes`` over ``num_positions``
    candidate positions (static ints): ``options.score_tile``, or for "auto" 128 on a GPU or
    with the Pallas kernel (its measured setting), and on a CPU with XLA 8 while the batch has
    fewer than 16 episodes per position, else 32.  A position's last tile is padding on
    average half full, and the tiles are a loop whose trips cost on a CPU: the rule was fitted
    to the fastest of 8, 32 and 128 in the built-in room, office and floor at batches
    64-1024 and checked on a generated room (``experiments/scoring_rule.py``, BENCHMARKS.md).
    Never more than ``num_episodes``.  The backend is read when the scoring is traced: a
    compiled program is for one backend."""
    tile = options.score_tile
    if tile == "auto":
        if options.score_kernel != "xla" or jax.default_backend() != "cpu":
            tile = GPU_TILE
        elif num_episodes < CPU_TILE_SMALL_BELOW * num_positions:
            tile = CPU_TILE_SMALL
        else:
            tile = CPU_TILE_LARGE
    return min(tile, num_episodes)


def score_episodes(
    tables: Tables,
    position: jax.Array,
    p: jax.Array,
    active: jax.Array,
    options: ExecOptions = DEFAULT_OPTIONS,
) -> Scores:
    """Scores of a batch of beliefs, each at its own position (grouped).

    Episodes are sorted by position and packed into tiles of :func:`score_tile` episodes
    (at most E) that share one position; each tile reads its position's tables once and costs
    one gather (sparse) or one (tile x A) @ (A x (2V + P + 1)) product (dense), and empty tiles
    are skipped by a ``lax.cond``.  There are at most ``ceil(E / tile) + P`` tiles, so the work
    is that of the episodes themselves plus at most ``tile - 1`` padding episodes per position.
    Inactive (finished) episodes are not scored (their rows are zero).

    The products run in ``options.score_precision``; ``options.score_kernel`` "pallas" (or
    "pallas_interpret") computes all tiles of dense tables in one Pallas kernel
    (:func:`jaxsearch.tile_kernel.gathered_tile_products`), whose tiles are the tile rounded up
    to :func:`jaxsearch.tile_kernel.kernel_tile`.

    Args:
        position: i32[E]; p: f32[E, A]; active: bool[E].
    Returns:
        Scores with leading axis E.
    """
    num_e = p.shape[0]
    num_p = tables.num_positions
    width = 2 * tables.num_views + num_p + 1
    tile = score_tile(options, num_e, num_p)
    if options.score_kernel != "xla":
        return _kernel_scores(tables, position, p, active, tile, options)

    tile_rows, tile_position = tile_layout(position, active, num_p, tile)
    num_tiles = tile_position.shape[0]

    def one(t):
        pos, rows = tile_position[t], tile_rows[t]
        return jax.lax.cond(
            pos >= 0,
            lambda: _tile_scores(tables, p, rows, pos, options.score_precision),
            lambda: jnp.zeros((tile, width), jnp.float32),
        )

    out = jax.lax.map(one, jnp.arange(num_tiles))
    return _split(tables, untile(out, tile_rows, num_e))


def mix_views(
    tables: ViewTables,
    position: jax.Array,
    weights: jax.Array,
    active: jax.Array,
    options: ExecOptions = DEFAULT_OPTIONS,
) -> jax.Array:
    """sum_v weights[e, v] b_v(position[e]) for each episode of a batch, f32[E, A]: a mixture
    of the views' detection functions (dense tables), the transpose of the scoring product.

    By the tiles of :func:`score_episodes`: each tile of episodes that share a position takes
    one (tile x V) @ (V x A) product with that position's view rows, so neither the product
    nor its gradient gathers the V rows per episode.  Inactive episodes get zeros.

    Args:
        position: i32[E]; weights: f32[E, V]; active: bool[E].
    """
    if isinstance(tables, SparseViewTables):
        raise ValueError("mix_views needs dense view tables (ViewTables)")
    num_e = weights.shape[0]
    width = tables.blocks.shape[-1]
    tile = score_tile(options, num_e, tables.num_positions)
    tile_rows, tile_position = tile_layout(position, active, tables.num_positions, tile)

    def one(t):
        pos, rows = tile_position[t], tile_rows[t]

        def product():
            block = jax.lax.dynamic_index_in_dim(tables.blocks, pos, keepdims=False)
            w = weights.at[rows].get(mode="clip")  # T, V
            return jnp.matmul(w, block[: tables.num_views], precision=_HI)

        return jax.lax.cond(pos >= 0, product, lambda: jnp.zeros((tile, width), jnp.float32))

    out = jax.lax.map(one, jnp.arange(tile_position.shape[0]))
    return untile(out, tile_rows, num_e)


def _kernel_scores(tables, position, p, active, tile, options, miss=None):
    """:func:`score_episodes` (and with ``miss``, :func:`score_episodes_after_misses`) through
    the Pallas kernel."""
    if isinstance(tables, SparseViewTables):
        raise ValueError(f"score_kernel {options.score_kernel!r} needs dense tables")
    tile_rows, tile_position = tile_layout(
        position, active, tables.num_positions, tile_kernel.kernel_tile(tile)
    )
    out = tile_kernel.gathered_tile_products(
        p,
        tables.blocks,
        tile_rows,
        tile_position,
        miss,
        rows_per_program=options.kernel_lanes,
        voxel_splits=options.kernel_voxel_splits,
        num_warps=options.kernel_num_warps,
        num_stages=options.kernel_num_stages,
        precision=options.score_precision,
        interpret=options.score_kernel == "pallas_interpret",
    )
    products, p_new = out if miss is not None else (out, None)
    scores = _split(tables, untile(products, tile_rows, p.shape[0]))
    return scores if miss is None else (scores, p_new)


def score_episodes_after_misses(
    tables: ViewTables,
    position: jax.Array,
    p: jax.Array,
    active: jax.Array,
    view: jax.Array,
    norm: jax.Array,
    options: ExecOptions,
) -> tuple[Scores, jax.Array]:
    """Eq. (2) for each active episode's missed look, then its scores, in one pass of the Pallas
    kernel over the beliefs (read once, the missed ones written once).

    Episode e with ``view[e] >= 0`` missed that view at ``position[e]``; its belief becomes
    p (1 - b) / ``norm[e]`` (:func:`jaxsearch.belief.bayes_update`; p_out's update is the
    caller's) before it is scored, as :func:`score_episodes` with ``options`` (a Pallas
    ``score_kernel``) would score the updated beliefs.

    Args:
        position: i32[E]; p: f32[E, A]; active: bool[E] (an inactive episode is neither
            updated nor scored); view: i32[E] (-1: no missed look); norm: f32[E].
    Returns:
        (Scores with leading axis E, the beliefs f32[E, A] after the misses).
    """
    if options.score_kernel == "xla":
        raise ValueError("score_episodes_after_misses needs a Pallas score_kernel")
    tile = score_tile(options, p.shape[0], tables.num_positions)
    return _kernel_scores(tables, position, p, active, tile, options, (view, norm))


def untile(out: jax.Array, tile_rows: jax.Array, num_e: int) -> jax.Array:
    """Tiles' scores f32[N_t, T, W] back to one row per episode, f32[E, W] (episodes in no
    tile, the finished ones, get zeros)."""
    width = out.shape[-1]
    flat = out.reshape(-1, width)
    return jnp.zeros((num_e + 1, width), jnp.float32).at[tile_rows.ravel()].set(flat)[:num_e]


def score_all(tables: Tables, p: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(detect f32[P, V], cover f32[P, V], union f32[P]) of a belief p: f32[A] at every position."""
    s = jax.vmap(lambda j: score_position(tables, j, p))(jnp.arange(tables.num_positions))
    return s.detect, s.cover, s.union[0]


TIE_RTOL = 1e-5


def first_best(scores: jax.Array, rtol: float = TIE_RTOL) -> jax.Array:
    """Index of the best score, treating scores within ``rtol`` (relative) of the maximum as tied
    and taking the lowest index among them, i32[].

    Scores that are equal in exact arithmetic (two positions whose unions hold the same voxels,
    symmetric views) come out a few ulps apart in float32 depending on summation order, which
    differs between devices and libraries; this makes such ties break the same way everywhere.
    """
    best = jnp.max(scores)
    tied = scores >= best - rtol * jnp.abs(best)
    return jnp.argmax(tied).astype(jnp.int32)


def look_costs(pan: jax.Array, tilt: jax.Array, config: StaticConfig, params: Params) -> jax.Array:
    """t(f) (s) of every view from the current pan and tilt (rad), f32[V]: the slew, the look
    time and, when ``params.attention.enabled``, the saliency time."""
    angles = view_angles(config, params)
    return sensor.look_cost(pan, tilt, angles[:, 0], angles[:, 1], params, params.attention.enabled)


def view_utilities(detect: jax.Array, cost: jax.Array) -> jax.Array:
    """E(f) = P_Psi(f) / t(f) for the views of one position: f32[V] / f32[V]."""
    return detect / cost


def must_move(cover_here: jax.Array, params: Params) -> jax.Array:
    """The move rule: True when every view here covers less than theta_move (cover: f32[V])."""
    return jnp.max(cover_here) < params.theta_move


def move_scores(
    union_prob: jax.Array, travel_m: jax.Array, here: jax.Array, params: Params
) -> jax.Array:
    """Where-to-move score of every position, f32[P]; the current one gets -inf.

    Paper: Prob_Psi_j = sum of p over the union of influence ranges at j (``union_prob``, f32[P]).
    With ``params.move_by_cost`` it is divided by (travel time + one look's time).  Unreachable
    positions (infinite ``travel_m``) get -inf.
    """
    cost = sensor.travel_time(travel_m, params) + params.look_time_s
    score = jnp.where(params.move_by_cost, union_prob / cost, union_prob)
    score = jnp.where(jnp.isfinite(travel_m), score, -jnp.inf)
    return score.at[here].set(-jnp.inf)
