"""AIM: Attention based on Information Maximization (Bruce & Tsotsos), batched in JAX.

For an image I (f32[H, W, 3], RGB in [0, 1]):

1. responses r_k = I correlated with filter k of the ICA bank (:mod:`jaxsearch.attention.basis`,
   f32[K, P, P, 3]) at every pixel, the image reflect-padded by P // 2 so that the output keeps
   H x W (by FFT);
2. the density of each filter's response over the image estimated by a histogram of ``bins``
   equal bins between that response's minimum and maximum (the paper's eq. (3) with the context
   Psi = the whole image and a box kernel);
3. self-information info(x) = sum_k -log p_k(r_k(x)) (the filters are independent, eq. (4));
4. a Gaussian blur of ``blur_sigma_px`` (reflect padding).

Bins: 64 by default.  A 160 x 120 frame has 19 200 responses per filter, about 300 per bin on
average, so the estimate of a common response is stable while a rare one (a few hundred pixels
of a singleton) still falls in a bin of its own.  The shipped basis (12 filters of 9 x 9 px)
puts the maximum on colour and orientation singletons of synthetic search arrays in 100% of
200 per family (docs/attention.md; ``python experiments/aim_popout.py``); the tests check the
default.  The map is in nats (not normalized);
:func:`jaxsearch.attention.fusion.normalize` maps it to [0, 1].
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.attention.basis import load_basis

DEFAULT_BINS = 64
DEFAULT_BLUR_SIGMA_PX = 3.0


@functools.lru_cache(maxsize=1)
def _shipped_filters() -> np.ndarray:
    return load_basis()[0]


def filter_spectrum(filters: jax.Array, height: int, width: int) -> jax.Array:
    """The filters' FFT at the padded size of ``height`` x ``width`` images: complex64
    [K, height + P - 1, (width + P - 1) // 2 + 1, 3] of filters f32[K, P, P, 3] (flipped:
    the product with an image's FFT correlates).  It depends only on the filters and the frame
    size, so callers that search many frames compute it once (:func:`frozen_spectrum`)."""
    p = filters.shape[1]
    size = (height + p - 1, width + p - 1)
    return jnp.fft.rfft2(filters[:, ::-1, ::-1, :], s=size, axes=(1, 2))


def frozen_spectrum(filters: jax.Array, height: int, width: int) -> jax.Array:
    """:func:`filter_spectrum` of concrete ``filters`` computed now, also while a caller is
    being traced (a constant of the program, not an FFT it runs for every frame: XLA does not
    fold it)."""
    with jax.ensure_compile_time_eval():
        return filter_spectrum(jnp.asarray(filters, jnp.float32), height, width)


def responses(
    images: jax.Array, filters: jax.Array, spectrum: jax.Array | None = None
) -> jax.Array:
    """Filter responses f32[B, H, W, K] of images f32[B, H, W, 3] to filters f32[K, P, P, 3]:
    out[b, y, x, k] = sum_{i, j, c} padded[b, y + i, x + j, c] filters[k, i, j, c] with the
    image reflect-padded by P // 2 (so the output keeps H x W).

    Computed by FFT (the correlation of the padded image with each filter; the cropped part has
    no wrap-around), which is faster on a CPU than ``lax.conv`` with 3 input channels.  The
    product of the spectra is a broadcast multiply and a sum over the 3 colour channels, not an
    ``einsum`` (XLA makes that 12 740 tiny complex matrix products: 7x slower on a CPU), and the
    inverse FFT runs on filter-major maps (contiguous 2-D transforms: 2x faster than with the
    filter axis last); ``python experiments/look_costs.py`` measures the frame's cost.
    ``spectrum``: the filters' :func:`filter_spectrum` at this size, if the caller has it (the
    same values; computed here when None).
    """
    p = filters.shape[1]
    pad = p // 2
    _, h, w, _ = images.shape
    padded = jnp.pad(images, ((0, 0), (pad, p - 1 - pad), (pad, p - 1 - pad), (0, 0)), "reflect")
    size = (h + p - 1, w + p - 1)
    kernel_f = filter_spectrum(filters, h, w) if spectrum is None else spectrum
    image_f = jnp.fft.rfft2(padded, axes=(1, 2))  # B, H', W'/2 + 1, 3
    prod = jnp.sum(image_f[:, None] * kernel_f[None], axis=-1)  # B, K, H', W'/2 + 1
    full = jnp.fft.irfft2(prod, s=size, axes=(2, 3))
    crop = full[:, :, p - 1 : p - 1 + h, p - 1 : p - 1 + w]
    return jnp.moveaxis(crop, 1, -1).astype(jnp.float32)


HISTOGRAMS = ("auto", "scatter", "packed")
"""Ways to count the histogram of :func:`self_information` (both give the same counts):
"scatter" adds each response to its bin (``segment_sum``), the fastest on a CPU; "packed"
compares every response with every bin, four bins per 32-bit word with an 8-bit counter each,
over runs of :data:`PACKED_RUN` pixels: no scatter, which is what a GPU wants (BENCHMARKS.md);
"auto" is "scatter" on a CPU and "packed" elsewhere."""

PACKED_RUN = 240
"""Pixels per run of the "packed" histogram: a run's count of one bin must fit 8 bits."""


FLAT_RTOL, FLAT_ATOL = 1e-4, 1e-6
"""A set of values whose spread is at most FLAT_RTOL (|min| + |max|) + FLAT_ATOL counts as
constant: a featureless image's responses (and AIM maps) differ only by rounding, which the
histogram and the min-max normalization would otherwise stretch into "structure"."""


def is_flat(lo, hi):
    """Whether values spanning [lo, hi] count as constant (:data:`FLAT_RTOL`)."""
    return hi - lo <= FLAT_RTOL * (jnp.abs(lo) + jnp.abs(hi)) + FLAT_ATOL


def _bin_index(resp: jax.Array, bins: int) -> jax.Array:
    """i32[N, K]: the bin of each response f32[N, K] in its filter's ``bins`` equal bins from
    the minimum to the maximum (all in bin 0 for a filter whose responses are flat)."""
    lo, hi = resp.min(axis=0), resp.max(axis=0)
    span = jnp.maximum(hi - lo, 1e-12)
    idx = jnp.clip(jnp.floor((resp - lo) / span * bins).astype(jnp.int32), 0, bins - 1)
    return jnp.where(is_flat(lo, hi), 0, idx)


def _counts_scatter(idx: jax.Array, bins: int) -> jax.Array:
    """Scatter-add counts: i32[K, bins] of the bin indices i32[N, K]."""
    n, k = idx.shape
    seg = idx + bins * jnp.arange(k, dtype=jnp.int32)[None, :]
    counts = jax.ops.segment_sum(jnp.ones(n * k, jnp.int32), seg.ravel(), num_segments=k * bins)
    return counts.reshape(k, bins)


def _counts_packed(idx: jax.Array, bins: int) -> jax.Array:
    """Compare-and-sum with four 8-bit counters per uint32 word (bins 4g .. 4g + 3 in word g),
    summed over runs of PACKED_RUN pixels (no counter passes 255), then unpacked and added."""
    n, k = idx.shape
    groups = -(-bins // 4)
    runs = -(-n // PACKED_RUN)
    t = jnp.pad(idx.T, ((0, 0), (0, runs * PACKED_RUN - n)), constant_values=4 * groups)
    t = t.reshape(k, runs, PACKED_RUN)  # the padding's group matches no word
    word = jnp.left_shift(jnp.uint32(1), (8 * (t & 3)).astype(jnp.uint32))
    hit = (t >> 2)[:, :, None, :] == jnp.arange(groups, dtype=jnp.int32)[:, None]
    packed = jnp.sum(jnp.where(hit, word[:, :, None, :], jnp.uint32(0)), axis=-1)  # K, runs, G
    lanes = (packed[..., None] >> (8 * jnp.arange(4, dtype=jnp.uint32))) & jnp.uint32(255)
    return lanes.sum(axis=1, dtype=jnp.int32).reshape(k, 4 * groups)[:, :bins]


_COUNTS = {"scatter": _counts_scatter, "packed": _counts_packed}


def bin_counts(idx: jax.Array, bins: int, histogram: str = "auto") -> jax.Array:
    """i32[K, bins]: how many of the N bin indices i32[N, K] of each filter fall in each bin,
    counted the ``histogram`` way (:data:`HISTOGRAMS`)."""
    if histogram not in HISTOGRAMS:
        raise ValueError(f"histogram = {histogram!r}; allowed {HISTOGRAMS}")
    if histogram != "auto":
        return _COUNTS[histogram](idx, bins)
    return jax.lax.platform_dependent(
        idx,
        cpu=lambda i: _counts_scatter(i, bins),
        default=lambda i: _counts_packed(i, bins),
    )


def self_information(resp: jax.Array, bins: int, histogram: str = "auto") -> jax.Array:
    """sum_k -log p_k(r_k(x)), f32[H, W], for one image's responses f32[H, W, K]; p_k is the
    histogram density of response k over the image (``bins`` equal bins, min to max), counted
    the ``histogram`` way (:data:`HISTOGRAMS`)."""
    h, w, k = resp.shape
    idx = _bin_index(resp.reshape(h * w, k), bins)
    counts = bin_counts(idx, bins, histogram)  # K, bins
    got = jnp.take_along_axis(counts.T, idx, axis=0)  # N, K: each response's bin count
    p = got.astype(jnp.float32) / (h * w)
    return -jnp.sum(jnp.log(p), axis=-1).reshape(h, w)


def gaussian_blur(maps: jax.Array, sigma_px: float) -> jax.Array:
    """Separable Gaussian blur of f32[B, H, W] maps (reflect padding; radius 3 sigma)."""
    if sigma_px <= 0:
        return maps
    r = max(1, int(np.ceil(3 * sigma_px)))
    x = np.arange(-r, r + 1)
    g = np.exp(-0.5 * (x / sigma_px) ** 2)
    g = jnp.asarray(g / g.sum(), maps.dtype)
    padded = jnp.pad(maps, ((0, 0), (r, r), (r, r)), "reflect")
    hp = padded.shape[1]
    rows = sum(g[i] * padded[:, :, i : i + maps.shape[2]] for i in range(2 * r + 1))
    return sum(g[i] * rows[:, i : i + hp - 2 * r, :] for i in range(2 * r + 1))


@functools.partial(jax.jit, static_argnames=("bins", "blur_sigma_px", "histogram"))
def aim_batch(
    images: jax.Array,
    filters: jax.Array,
    bins: int,
    blur_sigma_px: float,
    histogram: str = "auto",
    spectrum: jax.Array | None = None,
) -> jax.Array:
    """AIM maps f32[B, H, W] (nats) of images f32[B, H, W, 3]; jitted, no input checks.
    ``spectrum``: the filters' :func:`filter_spectrum` at this size (None: computed here)."""
    resp = responses(images.astype(jnp.float32), filters.astype(jnp.float32), spectrum)
    info = jax.vmap(lambda r: self_information(r, bins, histogram))(resp)
    return gaussian_blur(info, blur_sigma_px)


def aim_saliency(
    rgb,
    filters=None,
    bins: int = DEFAULT_BINS,
    blur_sigma_px: float = DEFAULT_BLUR_SIGMA_PX,
) -> jax.Array:
    """AIM saliency of an image f32[H, W, 3] (RGB in [0, 1]) or a batch f32[B, H, W, 3].

    Returns f32[H, W] (or f32[B, H, W]): self-information in nats, higher = rarer.  ``filters``
    defaults to the shipped ICA basis (:func:`jaxsearch.attention.basis.load_basis`).
    Raises ValueError naming the argument for a wrong shape, bins or sigma, and for values
    outside [0, 1] or not finite (checked on concrete inputs).
    """
    filters = _shipped_filters() if filters is None else filters
    p = int(np.shape(filters)[1])
    shape = tuple(np.shape(rgb))
    if len(shape) not in (3, 4) or shape[-1] != 3:
        raise ValueError(f"rgb has shape {shape}; expected (H, W, 3) or (B, H, W, 3)")
    h, w = shape[-3], shape[-2]
    if h <= p // 2 or w <= p // 2:
        raise ValueError(f"rgb is {h} x {w} px; AIM's {p} x {p} filters need at least {p // 2 + 1}")
    if not (isinstance(bins, int) and 2 <= bins <= 4096):
        raise ValueError(f"bins = {bins!r}; allowed int in [2, 4096]")
    if not 0.0 <= blur_sigma_px <= min(h, w) / 3:
        raise ValueError(f"blur_sigma_px = {blur_sigma_px!r}; allowed [0, {min(h, w) / 3:.1f}]")
    check_unit_range("rgb", rgb)
    batch = jnp.asarray(rgb, jnp.float32).reshape((-1, h, w, 3))
    spectrum = frozen_spectrum(filters, h, w)
    out = aim_batch(batch, jnp.asarray(filters), bins, float(blur_sigma_px), spectrum=spectrum)
    return out[0] if len(shape) == 3 else out


def check_unit_range(name: str, x) -> None:
    """ValueError unless a concrete array is finite and within [0, 1]."""
    if isinstance(x, jax.core.Tracer):
        return
    a = np.asarray(x)  # on the host: a concrete array, also while a caller is being traced
    lo, hi = float(a.min()), float(a.max())
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0.0 or hi > 1.0:
        raise ValueError(f"{name} values span [{lo}, {hi}]; allowed finite values in [0, 1]")
