"""Fusion of bottom-up (AIM) and object-based (backprojection) attention, as in the paper.

For one frame, with AIM's map a (nats) and the backprojection h (in [0, 1]):

* a_n = (a - min a) / (max a - min a), AIM normalized to [0, 1] over the frame;
* the salient mask M = [a_n > q-quantile of a_n] (paper: q = 0.8), or the smooth
  sigmoid(sharpness (a_n - threshold)) when ``mask_sharpness`` > 0.  The quantile comes from
  two order statistics (:func:`order_statistic`; on a CPU by bisection instead of a sort);
* the masked image's backprojection is h M (the backprojection of a black, masked-out pixel is 0,
  and chromaticity is blind to the mask's scale, so masking the image or the map is the same);
* conspicuity C = aim_weight a_n + hb_weight h M (paper 0.4 / 0.6), in [0, 1] when the weights
  sum to at most 1.

h is not rescaled per frame: the model histogram's peak is 1, so h says how typical of the target
a pixel's colour is, and a frame without target colours keeps a low h instead of having its best
background colour stretched to 1.  AIM has no absolute scale (its nats depend on the bin count
and the number of filters), so it is normalized per frame.

The salient pixels handed to the belief update are s = C M: conspicuity inside the mask, zero
outside (the paper maps "the salient locations" to 3D).  All functions take f32[..., H, W] maps
and are differentiable in the weights and the quantile (through the smooth mask).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch.attention.aim import is_flat
from jaxsearch.config import AttentionParams


def normalize(maps: jax.Array) -> jax.Array:
    """Min-max normalization of each f32[..., H, W] map to [0, 1]; a flat map (rounding only,
    :func:`jaxsearch.attention.aim.is_flat`) gives 0, not its rounding noise stretched."""
    lo = jnp.min(maps, axis=(-2, -1), keepdims=True)
    hi = jnp.max(maps, axis=(-2, -1), keepdims=True)
    out = (maps - lo) / jnp.maximum(hi - lo, 1e-12)
    return jnp.where(is_flat(lo, hi), 0.0, out)


def _sortable(x: jax.Array) -> jax.Array:
    """u32 keys of f32 values in the same order (the sign bit flipped for x >= 0, all bits for
    x < 0)."""
    bits = jax.lax.bitcast_convert_type(x, jnp.uint32)
    return jnp.where((bits >> 31) == 1, ~bits, bits | jnp.uint32(0x80000000))


def _order_statistics_by_bisection(x: jax.Array, ks: jax.Array) -> jax.Array:
    keys = _sortable(x)[..., None, :]  # ..., 1, N

    def halve(_, bounds):
        lo, hi = bounds  # ..., M
        mid = lo + (hi - lo) // 2
        enough = jnp.sum(keys <= mid[..., None], axis=-1) >= ks + 1
        return jnp.where(enough, lo, mid + 1), jnp.where(enough, mid, hi)

    start = jnp.broadcast_to(keys.min(-1), ks.shape), jnp.broadcast_to(keys.max(-1), ks.shape)
    found, _ = jax.lax.fori_loop(0, 32, halve, start)
    at = jnp.argmax(keys == found[..., None], axis=-1)
    return jnp.take_along_axis(x, at, axis=-1)


def _order_statistics_by_sort(x: jax.Array, ks: jax.Array) -> jax.Array:
    return jnp.take_along_axis(jnp.sort(x, axis=-1), ks, axis=-1)


def _order_statistics(x: jax.Array, ks: jax.Array) -> jax.Array:
    """The ks-th smallest values f32[..., M] of finite f32[..., N] along the last axis, for
    ks i32[..., M] (already in [0, N - 1]): bisection on a CPU, one sort elsewhere."""
    return jax.lax.platform_dependent(
        x, ks, cpu=_order_statistics_by_bisection, default=_order_statistics_by_sort
    )


def order_statistic(x: jax.Array, k: jax.Array) -> jax.Array:
    """The k-th smallest (0-based) value of finite f32[..., N] along the last axis, f32[...];
    ``k`` i32 broadcastable to x.shape[:-1], clipped to [0, N - 1].  Gradients flow to the
    element selected.

    On a CPU by bisection on the order-preserving u32 keys of the values: 32 rounds of counting
    the keys at or below the midpoint, exact, O(32 N), faster there than XLA's sort of a frame.
    Elsewhere by sorting, which is faster on a GPU.  Both give the same value."""
    n = x.shape[-1]
    k = jnp.broadcast_to(jnp.clip(jnp.asarray(k, jnp.int32), 0, n - 1), x.shape[:-1])
    return _order_statistics(x, k[..., None])[..., 0]


def quantile(x: jax.Array, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(q-quantile, its lower order statistic) of finite f32[..., N] along the last axis; ``q``
    a scalar or one per row (broadcastable to x.shape[:-1]).

    The quantile is ``jnp.quantile``'s default (linear interpolation between the order
    statistics at floor and ceil of q (N - 1)), equal to it up to float32 rounding.  In exact
    arithmetic the values above the quantile are exactly those above the lower order
    statistic; the hard mask compares with the latter, so it does not depend on rounding."""
    n = x.shape[-1]
    pos = jnp.asarray(q, jnp.float32) * jnp.float32(n - 1)
    low, high = jnp.floor(pos), jnp.ceil(pos)
    w_high = pos - low
    ks = jnp.clip(jnp.stack([low, high], axis=-1).astype(jnp.int32), 0, n - 1)  # both at once
    both = _order_statistics(x, jnp.broadcast_to(ks, x.shape[:-1] + (2,)))
    lo_v, hi_v = both[..., 0], both[..., 1]
    return lo_v * (1.0 - w_high) + hi_v * w_high, lo_v


def salient_mask(aim_n: jax.Array, params: AttentionParams) -> jax.Array:
    """The mask f32[..., H, W] in [0, 1] of normalized AIM maps: 1 above their
    ``mask_quantile`` (hard), or the sigmoid mask when ``mask_sharpness`` > 0."""
    flat = aim_n.reshape(aim_n.shape[:-2] + (-1,))
    thr, low = quantile(flat, params.mask_quantile)
    hard = (aim_n > low[..., None, None]).astype(aim_n.dtype)
    soft = jax.nn.sigmoid(params.mask_sharpness * (aim_n - thr[..., None, None]))
    return jnp.where(params.mask_sharpness > 0, soft, hard)


def fuse(aim: jax.Array, hb: jax.Array, params: AttentionParams) -> tuple[jax.Array, ...]:
    """(conspicuity C, mask M, salient s = C M), each f32[..., H, W], of AIM maps (nats) and
    backprojections (in [0, 1]) of the same frames."""
    aim_n = normalize(aim)
    mask = salient_mask(aim_n, params)
    consp = params.aim_weight * aim_n + params.hb_weight * hb * mask
    return consp, mask, consp * mask
