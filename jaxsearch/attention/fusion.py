"""Fusion of bottom-up (AIM) and object-based (backprojection) attention, as in the paper.

For one frame, with AIM's map a (nats) and the backprojection h (in [0, 1]):

* a_n = (a - min a) / (max a - min a), AIM normalized to [0, 1] over the frame;
* the salient mask M = [a_n > q-quantile of a_n] (paper: q = 0.8), or the smooth
  sigmoid(sharpness (a_n - threshold)) when ``mask_sharpness`` > 0;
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

from jaxsearch.config import AttentionParams


def normalize(maps: jax.Array) -> jax.Array:
    """Min-max normalization of each f32[..., H, W] map to [0, 1] (a constant map gives 0)."""
    lo = jnp.min(maps, axis=(-2, -1), keepdims=True)
    hi = jnp.max(maps, axis=(-2, -1), keepdims=True)
    return (maps - lo) / jnp.maximum(hi - lo, 1e-12)


def salient_mask(aim_n: jax.Array, params: AttentionParams) -> jax.Array:
    """The mask f32[..., H, W] in [0, 1] of normalized AIM maps: 1 above their
    ``mask_quantile`` (hard), or the sigmoid mask when ``mask_sharpness`` > 0."""
    flat = aim_n.reshape(aim_n.shape[:-2] + (-1,))
    thr = jnp.quantile(flat, params.mask_quantile, axis=-1)[..., None, None]
    hard = (aim_n > thr).astype(aim_n.dtype)
    soft = jax.nn.sigmoid(params.mask_sharpness * (aim_n - thr))
    return jnp.where(params.mask_sharpness > 0, soft, hard)


def fuse(aim: jax.Array, hb: jax.Array, params: AttentionParams) -> tuple[jax.Array, ...]:
    """(conspicuity C, mask M, salient s = C M), each f32[..., H, W], of AIM maps (nats) and
    backprojections (in [0, 1]) of the same frames."""
    aim_n = normalize(aim)
    mask = salient_mask(aim_n, params)
    consp = params.aim_weight * aim_n + params.hb_weight * hb * mask
    return consp, mask, consp * mask
