"""Object-based attention: histogram backprojection of the target's colours (Swain & Ballard).

1. The target template (f32[h, w, 3], RGB in [0, 1], the target roughly centred) is split into
   foreground and background by EM on a two-component Gaussian mixture over the pixels' RGB
   colours (:func:`em_foreground`).  Component 1 starts from the template's central half,
   component 0 from its border, so "foreground" is the component that holds the middle.
2. Colours are pixel-wise normalized to chromaticity r = R / (R + G + B) (and g, b likewise),
   which removes the shading and the illumination's intensity (:func:`chromaticity`); pixels
   darker than ``DARK`` (R + G + B below it) have no reliable chromaticity and count nowhere.
3. The model histogram M is the 3D histogram of the foreground's chromaticities, ``bins`` equal
   bins per channel over [0, 1], weighted by the foreground responsibilities and scaled so that
   its largest bin is 1 (:func:`color_histogram`).  Optionally the ratio histogram
   R = min(M / I, 1) with I the image's own histogram (both as distributions), which suppresses
   colours common in the image (:func:`ratio_histogram`).
4. The backprojection b(x, y) = M[bin(I'(x, y))] (eq. (5)), f32[H, W] in [0, 1]
   (:func:`backproject_histogram`).  Everything is jit- and vmap-able.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.attention.aim import check_unit_range

DARK = 0.03  # R + G + B below this: no chromaticity
DEFAULT_BINS = 16
EM_ITERATIONS = 30
HIGHEST = jax.lax.Precision.HIGHEST  # float32 products on a GPU too (its default is TF32)


def chromaticity(rgb: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(f32[..., 3] normalized rgb, bool[...] valid) of colours f32[..., 3]; invalid (too dark)
    pixels get zeros."""
    total = jnp.sum(rgb, axis=-1, keepdims=True)
    valid = total[..., 0] >= DARK
    chroma = jnp.where(valid[..., None], rgb / jnp.maximum(total, DARK), 0.0)
    return chroma, valid


def bin_index(chroma: jax.Array, bins: int) -> jax.Array:
    """Flat bin i32[...] of chromaticities f32[..., 3]: (r_bin * bins + g_bin) * bins + b_bin,
    each channel's bin floor(c * bins) clipped to [0, bins - 1]."""
    per = jnp.clip(jnp.floor(chroma * bins).astype(jnp.int32), 0, bins - 1)
    return (per[..., 0] * bins + per[..., 1]) * bins + per[..., 2]


def em_foreground(template: jax.Array, iterations: int = EM_ITERATIONS) -> jax.Array:
    """Foreground responsibility f32[h, w] in [0, 1] of each template pixel: EM on a
    two-component Gaussian mixture (full 3 x 3 covariances, regularized by 1e-4 I) over RGB.

    Initialisation: the foreground component from the central half of the template (rows and
    columns h/4 .. 3h/4), the background from the rest, equal weights."""
    h, w, _ = template.shape
    x = template.reshape(-1, 3).astype(jnp.float32)
    rows, cols = jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij")
    centre = (
        (rows >= h // 4) & (rows < h - h // 4) & (cols >= w // 4) & (cols < w - w // 4)
    ).reshape(-1)
    resp0 = jnp.stack([~centre, centre], axis=1).astype(jnp.float32)  # (N, 2): bg, fg

    def m_step(resp):
        n_k = jnp.sum(resp, axis=0) + 1e-6
        mean = jnp.matmul(resp.T, x, precision=HIGHEST) / n_k[:, None]
        diff = x[None, :, :] - mean[:, None, :]  # (2, N, 3)
        cov = jnp.einsum("kn,kni,knj->kij", resp.T, diff, diff, precision=HIGHEST)
        cov = cov / n_k[:, None, None]
        cov = cov + 1e-4 * jnp.eye(3)
        return n_k / x.shape[0], mean, cov

    def e_step(params):
        weight, mean, cov = params
        diff = x[None, :, :] - mean[:, None, :]
        sol = jnp.linalg.solve(cov[:, None], diff[..., None])[..., 0]
        maha = jnp.sum(diff * sol, axis=-1)
        logdet = jnp.linalg.slogdet(cov)[1]
        log_p = jnp.log(weight)[:, None] - 0.5 * (maha + logdet[:, None])
        return jax.nn.softmax(log_p, axis=0).T

    resp = jax.lax.fori_loop(0, iterations, lambda _, r: e_step(m_step(r)), resp0)
    return resp[:, 1].reshape(h, w)


def color_histogram(rgb: jax.Array, weights: jax.Array, bins: int = DEFAULT_BINS) -> jax.Array:
    """Weighted chromaticity histogram f32[bins, bins, bins] of pixels f32[..., 3] with weights
    f32[...] (dark pixels excluded), scaled so that its largest bin is 1 (all zeros when no
    pixel counts)."""
    chroma, valid = chromaticity(rgb)
    idx = bin_index(chroma, bins).reshape(-1)
    wts = (weights * valid).reshape(-1).astype(jnp.float32)
    hist = jax.ops.segment_sum(wts, idx, num_segments=bins**3)
    return (hist / jnp.maximum(hist.max(), 1e-12)).reshape(bins, bins, bins)


def ratio_histogram(model: jax.Array, image: jax.Array) -> jax.Array:
    """Swain & Ballard's ratio histogram min(M / I, 1), f32[bins, bins, bins], of a model
    histogram and an image f32[H, W, 3] (both as distributions; bins with no image pixel
    keep M's value capped at 1)."""
    bins = model.shape[0]
    image_hist = color_histogram(image, jnp.ones(image.shape[:-1]), bins)
    m = model / jnp.maximum(model.sum(), 1e-12)
    i = image_hist / jnp.maximum(image_hist.sum(), 1e-12)
    return jnp.where(i > 0, jnp.minimum(m / jnp.maximum(i, 1e-12), 1.0), jnp.minimum(model, 1.0))


def backproject_histogram(image: jax.Array, hist: jax.Array) -> jax.Array:
    """Eq. (5): b(x, y) = hist[bin(chromaticity(I(x, y)))], f32[H, W] in [0, 1]; 0 on dark
    pixels.  ``image`` f32[H, W, 3], ``hist`` f32[bins, bins, bins]."""
    chroma, valid = chromaticity(image)
    idx = bin_index(chroma, hist.shape[0])
    return jnp.where(valid, hist.reshape(-1)[idx], 0.0)


@functools.partial(jax.jit, static_argnames=("bins",))
def target_histogram(template: jax.Array, bins: int = DEFAULT_BINS) -> jax.Array:
    """The target's model histogram f32[bins, bins, bins]: chromaticities of the template's EM
    foreground, weighted by the foreground responsibility."""
    template = jnp.asarray(template, jnp.float32)
    return color_histogram(template, em_foreground(template), bins)


@functools.partial(jax.jit, static_argnames=("bins", "ratio"))
def _backproject(image, template, bins, ratio):
    hist = target_histogram(template, bins)
    if ratio:
        hist = ratio_histogram(hist, image)
    return backproject_histogram(image, hist)


def backproject(image, template, bins: int = DEFAULT_BINS, ratio: bool = False) -> jax.Array:
    """Backprojection f32[H, W] in [0, 1] of a target template f32[h, w, 3] onto an image
    f32[H, W, 3] (both RGB in [0, 1]); ``ratio`` uses the ratio histogram.  Raises ValueError
    naming the argument for a wrong shape, values outside [0, 1] or bad bins."""
    for name, arr in (("image", image), ("template", template)):
        shape = tuple(np.shape(arr))
        if len(shape) != 3 or shape[-1] != 3 or min(shape[:2]) < 2:
            raise ValueError(f"{name} has shape {shape}; expected (H, W, 3) with H, W >= 2")
        check_unit_range(name, arr)
    if not (isinstance(bins, int) and 2 <= bins <= 64):
        raise ValueError(f"bins = {bins!r}; allowed int in [2, 64]")
    return _backproject(
        jnp.asarray(image, jnp.float32), jnp.asarray(template, jnp.float32), bins, bool(ratio)
    )
