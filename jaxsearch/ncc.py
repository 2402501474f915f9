"""Normalized gray-scale correlation by integral images, for templates that are piecewise
constant on the target's 4 x 4 code cells: the template bank, the NCC of one template
(:func:`ncc_map`, equal to OpenCV's ``TM_CCOEFF_NORMED``) and the pieces the batched recognizer
(:class:`jaxsearch.recognizer.Recognizer`) scores a band of templates with."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.errors import ConfigError
from jaxsearch.target import CODE

__all__ = [
    "LUMA",
    "ROW_BAND_RATIO",
    "FrameSums",
    "Template",
    "TemplateGroup",
    "box_sums",
    "cell_edges",
    "corner_weights",
    "gray",
    "height_groups",
    "integral",
    "ncc_map",
    "ncc_scores",
    "read_block",
    "template_bank",
    "template_stats",
]

LUMA = (0.299, 0.587, 0.114)
ROW_BAND_RATIO = 0.8
"""Templates of neighbouring heights share one traced loop body (a band) while their window
rows (H - h + 1) stay within this fraction of the band's first.  The band scores its first
template's rows for all of them (invalid rows masked): on the default 160 x 120 bank 6 bodies
instead of 16 (one per height), for 12% more windows."""


@dataclasses.dataclass(frozen=True)
class Template:
    """One template of the bank: w x h pixels, cell boundaries (px) along x and y."""

    width: int
    height: int
    col_edges: tuple[int, ...]  # 5 boundaries 0 .. width
    row_edges: tuple[int, ...]  # 5 boundaries 0 .. height

    def image(self) -> np.ndarray:
        """The template as f32[h, w] of +1 / -1 (for people and for OpenCV's matchTemplate)."""
        code = np.asarray(CODE, np.float32)
        return np.repeat(np.repeat(code, np.diff(self.row_edges), 0), np.diff(self.col_edges), 1)


def cell_edges(size: int) -> tuple[int, ...]:
    """The 5 cell boundaries (px) of a template edge of ``size`` pixels."""
    return tuple(int(math.floor(k * size / 4 + 0.5)) for k in range(5))


def template_bank(config, focal_px: float, width: int, height: int) -> tuple[Template, ...]:
    """Templates covering every (width, height) a target in range can show in a frame of
    ``width`` x ``height`` pixels with focal length ``focal_px``: sizes on a geometric grid of
    ratio ``scale_step`` from the smallest (target at d_max, most foreshortened) to the largest
    (target at d_min), pairs with width / height in [min_width_ratio, max_size_ratio /
    min_height_ratio]."""
    half = 0.5 * config.edge_m  # the face is half an edge nearer than the target's centre
    s_far = focal_px * config.edge_m / max(config.d_max_m - half, 1e-3)
    s_near = focal_px * config.edge_m / max(config.d_min_m - half, 1e-3)
    lo = max(config.min_size_px, min(config.min_width_ratio, config.min_height_ratio) * s_far)
    hi = min(min(width, height), config.max_size_ratio * s_near)
    if s_far < config.min_size_px or lo > hi:
        raise ConfigError(
            f"RecognizerConfig: a target of edge {config.edge_m} m spans "
            f"{s_far:.1f} px at d_max_m = {config.d_max_m} m, below min_size_px = "
            f"{config.min_size_px}; shorten the range or enlarge the frame"
        )
    n = int(math.floor(math.log(hi / lo) / math.log(config.scale_step))) + 1
    sizes = sorted({int(round(lo * config.scale_step**k)) for k in range(n)} | {int(hi)})
    # a face is narrowed by turning it (down to min_width_ratio) but never made taller than
    # wide: templates narrower than min_width_ratio of their height would only match
    # junctions and edges (the false alarms seen in office1 were 12 x 24 px windows)
    aspect_lo = config.min_width_ratio
    aspect_hi = config.max_size_ratio / config.min_height_ratio
    return tuple(
        Template(w, h, cell_edges(w), cell_edges(h))
        for h in sizes
        for w in sizes
        if aspect_lo <= w / h <= aspect_hi
    )


def gray(rgb: jax.Array) -> jax.Array:
    """Luma f32[..., H, W] of rgb f32[..., H, W, 3]."""
    return jnp.matmul(rgb, jnp.asarray(LUMA, jnp.float32), precision=jax.lax.Precision.HIGHEST)


def integral(image: jax.Array) -> jax.Array:
    """Zero-padded integral image f32[H + 1, W + 1] of f32[H, W]."""
    s = jnp.cumsum(jnp.cumsum(image, axis=0), axis=1)
    return jnp.pad(s, ((1, 0), (1, 0)))


def read_block(a: jax.Array, r, c, ny: int, nx: int) -> jax.Array:
    """a[r + y, c + x] for y < ny, x < nx; ``r``, ``c`` ints or traced i32 (the block must lie
    inside ``a``: a dynamic slice past the edge would be moved back in)."""
    return jax.lax.dynamic_slice(a, (r, c), (ny, nx))


def box_sums(s: jax.Array, r0, r1, c0, c1, ny: int, nx: int) -> jax.Array:
    """Sums of the window rows [y + r0, y + r1) x cols [x + c0, x + c1) for all ny x nx (y, x),
    from an integral image ``s``; the bounds may be traced."""
    return (
        read_block(s, r1, c1, ny, nx)
        - read_block(s, r0, c1, ny, nx)
        - (read_block(s, r1, c0, ny, nx) - read_block(s, r0, c0, ny, nx))
    )


def corner_weights() -> np.ndarray:
    """f64[5, 5] weights of the cell corners in sum_cells code_ij * box_ij: corner (m, n) gets
    c[m-1, n-1] - c[m-1, n] - c[m, n-1] + c[m, n] (c = 0 outside the code)."""
    c = np.pad(np.asarray(CODE, np.float64), 1)
    return c[:-1, :-1] - c[:-1, 1:] - c[1:, :-1] + c[1:, 1:]


def ncc_scores(
    s, s2, offset, rows, cols, h, w, ny: int, nx: int, t_mean, t_energy, floor, min_relative
):
    """Zero-mean NCC f32[ny, nx] of a +-1 code template (cell edges ``rows``, ``cols``: 5 ints
    or i32[5]; height ``h`` and width ``w`` ints or traced) at the windows
    whose top-left pixel is (y, x), from the integral images ``s``, ``s2`` of the gray image minus
    ``offset`` and of its square.  ``t_mean``, ``t_energy``: the template's mean and sum of
    squared deviations; windows with energy at most ``floor`` or below ``min_relative`` times
    their mean gray level (as a standard deviation) score 0."""
    # sum(T * I) as a weighted sum of integral-image reads at the cell corners
    cross = jnp.zeros((ny, nx), jnp.float32)
    for (m, k), weight in np.ndenumerate(corner_weights()):
        if weight != 0.0:
            cross = cross + float(weight) * read_block(s, rows[m], cols[k], ny, nx)
    n = jnp.asarray(h, jnp.float32) * jnp.asarray(w, jnp.float32)
    total = box_sums(s, 0, h, 0, w, ny, nx)
    energy = box_sums(s2, 0, h, 0, w, ny, nx) - total * total / n
    numerator = cross - t_mean * total
    mean = total / n + offset
    ok = (energy > floor) & (energy >= n * (min_relative * mean) ** 2)
    score = numerator / jnp.sqrt(jnp.maximum(energy, floor) * t_energy)
    return jnp.where(ok, jnp.clip(score, -1.0, 1.0), 0.0)


def template_stats(template: Template, min_contrast: float) -> tuple[np.float32, ...]:
    """(mean, sum of squared deviations, smallest counting window energy) of a template."""
    t_img = template.image()
    n = template.height * template.width
    return (
        np.float32(t_img.mean()),
        np.float32(((t_img - t_img.mean()) ** 2).sum()),
        np.float32(max(min_contrast**2 * n, 1e-12 * n)),
    )


def ncc_map(
    image: jax.Array, template: Template, min_contrast: float = 0.0, min_relative: float = 0.0
) -> jax.Array:
    """Zero-mean NCC of ``template`` at every placement of a gray image f32[H, W]:
    f32[H - h + 1, W - w + 1], entry (y, x) for the window whose top-left pixel is (y, x).
    Equal to OpenCV's ``matchTemplate(image, template.image(), TM_CCOEFF_NORMED)``, except that
    windows with gray standard deviation below ``min_contrast`` or below ``min_relative`` times
    their mean gray level score 0."""
    h, w = template.height, template.width
    big_h, big_w = image.shape
    offset = jnp.mean(image)
    centred = image - offset  # smaller sums, less cancellation in float32
    t_mean, t_energy, floor = template_stats(template, min_contrast)
    return ncc_scores(
        integral(centred), integral(centred * centred), offset, template.row_edges,
        template.col_edges, h, w, big_h - h + 1, big_w - w + 1, t_mean, t_energy, floor,
        min_relative,
    )  # fmt: skip


class TemplateGroup(NamedTuple):
    """A run of the bank's templates (a band of neighbouring heights), with their per-template
    values as arrays (one traced body scores them all: :meth:`Recognizer._group_best`)."""

    count: int
    rows: int  # window rows scored: H - (lowest height) + 1
    columns: int  # window columns scored: W - (narrowest width) + 1
    height: np.ndarray  # i32[n]
    row_edges: np.ndarray  # i32[n, 5]
    width: np.ndarray  # i32[n]
    col_edges: np.ndarray  # i32[n, 5]
    t_mean: np.ndarray  # f32[n] mean of the +-1 template
    t_energy: np.ndarray  # f32[n] sum of its squared deviations
    floor: np.ndarray  # f32[n] the smallest window energy that counts (min_contrast)


def height_groups(
    bank: tuple[Template, ...], config, frame_width: int, frame_height: int
) -> list[TemplateGroup]:
    """The bank split into runs (bands) in bank order, so that ties break as in a loop over the
    bank: a template joins the current band while its window rows are at least
    :data:`ROW_BAND_RATIO` times the band's most rows."""
    groups: list[list[Template]] = []
    for t in bank:
        most = frame_height - min(x.height for x in groups[-1]) + 1 if groups else 0
        if groups and frame_height - t.height + 1 >= ROW_BAND_RATIO * most:
            groups[-1].append(t)
        else:
            groups.append([t])
    out = []
    for ts in groups:
        stats = np.array([template_stats(t, config.min_contrast) for t in ts], np.float32)
        out.append(
            TemplateGroup(
                count=len(ts),
                rows=frame_height - min(t.height for t in ts) + 1,
                columns=frame_width - min(t.width for t in ts) + 1,
                height=np.array([t.height for t in ts], np.int32),
                row_edges=np.array([t.row_edges for t in ts], np.int32),
                width=np.array([t.width for t in ts], np.int32),
                col_edges=np.array([t.col_edges for t in ts], np.int32),
                t_mean=stats[:, 0],
                t_energy=stats[:, 1],
                floor=stats[:, 2],
            )
        )
    return out


class FrameSums(NamedTuple):
    """What every template reads off one frame, zero-padded to 2 H (+ 1) rows and 2 W (+ 1)
    columns so that a band's window rows and columns (at most H and W) read from any template
    cell edge stay in range.

    s, s2: integral images f32[2 H + 1, 2 W + 1] of the gray image minus its mean (offset) and
    of its square; sz, sz2: the same of the clipped depth minus its mean; expected:
    f32[2 H, 2 W] upright face size at each pixel's depth; in_range: bool[2 H, 2 W];
    offset: f32[]."""

    s: jax.Array
    s2: jax.Array
    sz: jax.Array
    sz2: jax.Array
    expected: jax.Array
    in_range: jax.Array
    offset: jax.Array
