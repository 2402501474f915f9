"""The dense scoring's gathered tile products as one Pallas (Triton) kernel, for the GPU
(``ExecOptions.score_kernel = "pallas"``).

:func:`jaxsearch.planner.score_episodes` packs the beliefs into tiles of episodes that share a
position and multiplies each tile by its position's block.  In XLA that gathers each tile's
beliefs into a new array (one more read and write of every belief) before the product; this
kernel reads each belief row straight from the batch (the gather is its load) and multiplies
it in chunks of voxels, accumulating the tile's scores on chip.

Given the misses of the previous looks (``miss``), the kernel also applies eq. (2) to each
missed belief as it reads it, writes the updated belief back in place and scores that: the
update's own pass over the beliefs (read, the view's row, write) disappears into the scoring's
read.  The search loop defers each miss to the next iteration's scoring for this
(:func:`jaxsearch.sim.scoring.defers_update`).

Its loads vectorize only when every belief row starts on a 16-byte boundary, so the search
loop pads the beliefs and tables to a multiple of ``VOXEL_MULTIPLE`` voxels when it uses the
kernel (:func:`jaxsearch.sim.scoring.loop_inputs`).  It pays with bf16x3 products (tensor
cores); in float32 (the CUDA cores) it is slower than XLA.  Its figures are in BENCHMARKS.md.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pltriton

VOXEL_MULTIPLE = 64
LANES = 128  # belief rows per kernel program (with 8 warps, the best of the settings measured)
CHUNK = 64  # voxels per step of a program
VOXEL_SPLITS = 8  # programs per lane group, each over 1/8 of the voxels (the best measured)
NUM_WARPS = None  # Triton's warps per program; None: one per 16 lanes (64 lanes 4, 128 lanes 8)
NUM_STAGES = 3  # Triton's software pipelining stages of a program's loop


def kernel_tile(tile: int) -> int:
    """The kernel's tile for a requested ``tile`` episodes: the next power of two, at least 16
    (Triton's smallest product), so that its programs of ``min(LANES, tile)`` rows divide it."""
    return max(16, 1 << (tile - 1).bit_length())


def row_pieces(num_rows: int) -> tuple[tuple[int, int], ...]:
    """Split ``num_rows`` block rows into (first row, rows) pieces of powers of two, at least 16
    each (Triton's smallest product), covering them with the least padding: 74 -> 64 + 16."""
    pieces, start = [], 0
    while start < num_rows:
        left = num_rows - start
        size = max(16, 1 << (left.bit_length() - 1))
        if size < left and 2 * size - left < 16:  # one piece of the next power covers it
            size *= 2
        pieces.append((start, size))
        start += size
    return tuple(pieces)


def _split_bf16(x: jax.Array, interpret: bool) -> tuple[jax.Array, jax.Array]:
    """x (f32) split as hi + lo: (hi, lo) in bf16, hi the rounding of x and lo that of x - hi
    (bf16x3 drops lo's own remainder and the product of the two lows).  In the interpreter the
    kernel is plain XLA, and XLA's GPU compiler drops a round trip f32 -> bf16 -> f32 (it allows
    excess precision), which made lo zero and bf16x3 a single bf16 product there (found on an
    H100); ``reduce_precision`` rounds hi in a way it keeps."""
    if interpret:
        hi = jax.lax.reduce_precision(x, exponent_bits=8, mantissa_bits=7)
        return hi.astype(jnp.bfloat16), (x - hi).astype(jnp.bfloat16)
    hi = x.astype(jnp.bfloat16)
    return hi, (x - hi.astype(jnp.float32)).astype(jnp.bfloat16)


def _product(x: jax.Array, w: jax.Array, precision: str, interpret: bool = False) -> jax.Array:
    """x f32[T, K] @ w f32[R, K].T in ``precision``, f32[T, R]."""
    if precision == "bf16x3":  # x w = xh wh + xh wl + xl wh, each split exact in bf16
        (xh, xl), (wh, wl) = _split_bf16(x, interpret), _split_bf16(w, interpret)
        dot = functools.partial(
            pltriton.dot, trans_b=True, precision=jax.lax.DotAlgorithmPreset.BF16_BF16_F32
        )
        return dot(xl, wh) + dot(xh, wl) + dot(xh, wh)
    return pltriton.dot(x, w, trans_b=True, precision=jax.lax.Precision.HIGHEST)


@functools.partial(
    jax.jit,
    static_argnames=(
        "rows_per_program",
        "chunk",
        "voxel_splits",
        "precision",
        "interpret",
        "num_warps",
        "num_stages",
        "belief_eviction",
    ),
)
def gathered_tile_products(
    p: jax.Array,
    blocks: jax.Array,
    tile_rows: jax.Array,
    tile_position: jax.Array,
    miss: tuple[jax.Array, jax.Array] | None = None,
    rows_per_program: int = LANES,
    chunk: int = CHUNK,
    voxel_splits: int = VOXEL_SPLITS,
    precision: str = "highest",
    interpret: bool = False,
    num_warps: int | None = NUM_WARPS,
    num_stages: int = NUM_STAGES,
    belief_eviction: str | None = None,
) -> jax.Array | tuple[jax.Array, jax.Array]:
    """Each tile's beliefs times its position's block, f32[N_t, T, R] (zero rows for a tile at
    position -1 and for unused lanes); with ``miss``, first each belief's eq. (2) update.

    Args:
        p: f32[E, A] beliefs; blocks: f32[P, R, A]; tile_rows: i32[N_t, T] episode of each lane
            (E or more: an unused lane, whose row is zero; an episode in at most one lane when
            ``miss`` is given); tile_position: i32[N_t] (-1: an empty tile).
        miss: (view i32[E], norm f32[E]): each episode in a tile whose ``view`` >= 0 missed that
            view (block row) at its tile's position, and its belief first becomes eq. (2)'s
            p (1 - b) / norm, with b that row (:func:`jaxsearch.belief.bayes_update`); the
            products are those of the updated beliefs.  Episodes in no tile keep theirs.
        rows_per_program: lanes per kernel program (a power of two dividing T); chunk: voxels
            per step of a program's loop (a power of two); voxel_splits: programs that share a
            lane group, each over its own 1 / voxel_splits of the voxels (their partial products
            are summed after the kernel; more programs keep more loads in flight); precision:
            one of ``config.KERNEL_PRECISIONS`` ("highest": float32 on the CUDA cores);
            interpret: run in Pallas's interpreter (any backend, for tests); num_warps (None:
            one per 16 lanes, the pairs measured best: 64 lanes with 4, 128 with 8),
            num_stages: Triton's; belief_eviction: Triton's eviction policy for the belief
            loads (None, "evict_first", "evict_last").
    Returns:
        The products; with ``miss``, (the products, the updated beliefs f32[E, A]).
    """
    num_e, num_a = p.shape
    _, num_r, _ = blocks.shape
    num_tiles, tile = tile_rows.shape
    lanes = min(rows_per_program, tile)
    if tile % lanes:
        raise ValueError(f"rows_per_program = {rows_per_program} must divide the tile ({tile})")
    pieces = row_pieces(num_r)
    steps = -(-num_a // chunk)
    splits = max(1, min(voxel_splits, steps))
    steps_per = -(-steps // splits)
    ragged = num_a % chunk or steps % splits
    update = miss is not None
    if interpret:  # one zero row more: the interpreter's gathers clip, so unused lanes point there
        p = jnp.concatenate([p, jnp.zeros((1, num_a), p.dtype)])
    view, norm = miss if update else (None, None)

    def kernel(position_ref, rows_ref, p_ref, blocks_ref, *refs):
        view_ref, norm_ref, *refs = refs if update else (None, None, *refs)
        out_refs, p_out_ref = (refs[:-1], refs[-1]) if update else (refs, None)
        pos = position_ref[pl.program_id(0)]
        first_step = pl.program_id(2) * steps_per
        rows = rows_ref[...]
        # a lane group with no episode (a tile's last, when its position has few) loads nothing
        busy = (pos >= 0) & (jnp.min(rows) < num_e)

        @pl.when(~busy)
        def _():
            for (_, size), out_ref in zip(pieces, out_refs, strict=True):
                out_ref[...] = jnp.zeros((lanes, size), jnp.float32)

        @pl.when(busy)
        def _():
            used = rows < num_e  # an unused lane loads zeros
            lane_rows = jnp.minimum(rows, num_e) if interpret else rows
            if update:
                v = pltriton.load(view_ref.at[lane_rows], mask=used, other=-1)
                hit = v >= 0
                n = pltriton.load(norm_ref.at[lane_rows], mask=hit, other=1.0)
                v = jnp.maximum(v, 0)

            def step(i, accs):
                cols = pl.multiple_of((first_step + i) * chunk, chunk) + jnp.arange(chunk)
                col_ok = cols < num_a if ragged else jnp.ones(chunk, bool)
                x = pltriton.load(
                    p_ref.at[lane_rows[:, None], cols[None, :]],
                    mask=used[:, None] & col_ok[None, :],
                    other=0.0,
                    eviction_policy=belief_eviction,
                )
                if update:
                    upd = hit[:, None] & col_ok[None, :]
                    b = pltriton.load(
                        blocks_ref.at[pos, v[:, None], cols[None, :]], mask=upd, other=0.0
                    )
                    x = jnp.where(upd, x * (1.0 - b) / n[:, None], x)
                    pltriton.store(p_out_ref.at[lane_rows[:, None], cols[None, :]], x, mask=upd)
                out = []
                for (first, size), acc in zip(pieces, accs, strict=True):
                    block_rows = first + jnp.arange(size)
                    w = pltriton.load(
                        blocks_ref.at[pos, block_rows[:, None], cols[None, :]],
                        mask=(block_rows < num_r)[:, None] & col_ok[None, :],
                        other=0.0,
                    )
                    out.append(acc + _product(x, w, precision, interpret))
                return tuple(out)

            zeros = tuple(jnp.zeros((lanes, size), jnp.float32) for _, size in pieces)
            accs = jax.lax.fori_loop(0, steps_per, step, zeros)
            for acc, out_ref in zip(accs, out_refs, strict=True):
                out_ref[...] = acc

    whole = lambda a: pl.BlockSpec(a.shape, lambda t, s, k: (0,) * a.ndim)  # noqa: E731
    params = (
        None
        if interpret
        else pltriton.CompilerParams(
            num_warps=num_warps or max(1, lanes // 16), num_stages=num_stages
        )
    )
    extra = (view, norm) if update else ()
    outs = pl.pallas_call(
        kernel,
        out_shape=[
            jax.ShapeDtypeStruct((splits, num_tiles, tile, size), jnp.float32) for _, size in pieces
        ]
        + ([jax.ShapeDtypeStruct(p.shape, p.dtype)] if update else []),
        grid=(num_tiles, tile // lanes, splits),
        in_specs=[
            whole(tile_position),
            pl.BlockSpec((None, lanes), lambda t, s, k: (t, s)),
            whole(p),
            whole(blocks),
            *(whole(x) for x in extra),
        ],
        out_specs=[
            pl.BlockSpec((None, None, lanes, size), lambda t, s, k: (k, t, s, 0))
            for _, size in pieces
        ]
        + ([whole(p)] if update else []),
        input_output_aliases={2: len(pieces)} if update else {},
        interpret=interpret,
        compiler_params=params,
    )(tile_position, tile_rows, p, blocks, *extra)
    products = jnp.concatenate([o.sum(axis=0) for o in outs[: len(pieces)]], axis=-1)[..., :num_r]
    if not update:
        return products
    return products, outs[-1][:num_e]
