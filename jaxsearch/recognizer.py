"""The target and the recognizer on pixels: normalized gray-scale correlation (NCC) with a
template bank, batched in JAX.

The target is a cube of edge ``TARGET_EDGE_M`` (0.3 m) whose front face carries a 4 x 4 binary
code ``CODE`` (+1 bright, -1 dark; rows top to bottom, columns left to right as a camera facing
the front sees them).  The code is the outer product of (1, 1, -1, -1) down and (1, -1, -1, 1)
across: blocks of two cells survive the blur of a target 12 px wide at 3 m far better than
isolated cells do (codes with isolated cells, chosen for low correlation with textures, lost 20
points of detection rate), and the contrast test of step 2 keeps textures from passing for it.
:func:`face_code` is the one definition of that pattern; the renderer paints it and the
recognizer's templates are built from it.

Recognition (the paper: normalized gray-scale correlation, view dependent, range limited):

1. Gray levels of the frame (Rec. 601 luma).
2. For every template (w x h pixels) of the bank and every placement in the frame, the
   zero-mean normalized cross-correlation, exactly OpenCV's ``TM_CCOEFF_NORMED``:
   ``R = sum(T' I') / sqrt(sum(T'^2) sum(I'^2))`` with T', I' the template and the window minus
   their means.  The template is piecewise constant on its 4 x 4 cells, so every sum is a signed
   sum of box sums read off one integral image (25 reads per placement and template).
3. A placement counts only when the depth at its centre pixel puts the target inside the
   recognizer's range [d_min, d_max] and the template's size agrees with the size the target
   would have at that depth: width in [min_width_ratio, max_size_ratio] and height in
   [min_height_ratio, max_size_ratio] times ``f * edge / z``, and the depth over the middle
   2 x 2 cells of the window is that of one surface (spread at most ``max_depth_spread_m``).
   The distance is that of the target's centre, estimated as the depth ray's length to the
   face plus half an edge (the model's b is a function of the distance to the voxel the target
   is centred in).  The
   smallest width ratio is what makes the recognizer view dependent: the best-matching width of
   a face turned by phi is about 0.88 cos(phi) of its upright size (perspective and the cells'
   blur), so 0.60 puts the cut near 47 degrees; a face turned further is too narrow for every
   template that its depth allows.
4. The verdict is ``score >= threshold`` with score the best counting correlation.

Shapes: frames f32[H, W, 3] rgb in [0, 1], depth f32[H, W] z-depth (m, NaN for no return).
Everything is jit- and vmap-able; the bank is static (Python ints).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.errors import ConfigError, check_range
from jaxsearch.extrema import first_max
from jaxsearch.ncc import (
    FrameSums,
    Template,
    TemplateGroup,
    box_sums,
    gray,
    height_groups,
    integral,
    ncc_map,
    ncc_scores,
    read_block,
    template_bank,
)
from jaxsearch.params import pytree_dataclass
from jaxsearch.target import CODE, TARGET_EDGE_M, face_code

__all__ = [
    "CODE",
    "TARGET_EDGE_M",
    "Recognition",
    "Recognizer",
    "RecognizerConfig",
    "Template",
    "face_code",
    "gray",
    "map_frames",
    "ncc_map",
    "template_bank",
]


@dataclasses.dataclass(frozen=True)
class RecognizerConfig:
    """Settings of the pixel recognizer (static: they fix the template bank).

    Attributes:
        threshold: NCC score at or above which the target is declared found, in (0, 1].
        d_min_m, d_max_m: recognizer range (m); matches outside it do not count.
        edge_m: edge of the target's front face (m).
        min_width_ratio: narrowest template width relative to the upright size at the match's
            depth (the view dependence; 0.60 cuts near 47 degrees of facing).
        min_height_ratio: shortest template height relative to that size (the camera looks
            down or up at targets below or above it).
        max_size_ratio: largest template width or height relative to that size.
        scale_step: ratio between consecutive template sizes of the bank.
        min_size_px: smallest template edge (px); the code's cells must stay >= 2 px.
        min_contrast: windows whose gray standard deviation is below this score 0.
        min_relative_contrast: windows whose gray standard deviation is below this fraction of
            their mean gray level score 0.  The code is printed dark on bright (about 1 : 8), so
            the target's windows have a ratio near 0.8, while wood grain, plaster, fabric and
            floor tiles stay under 0.25: NCC alone is blind to contrast and matches them.
        max_depth_spread_m: a match's middle 2 x 2 cells must lie on one surface: the standard
            deviation of their depth at most this (m).  The face turned by 45 degrees spreads
            about 0.03 m there; junctions of furniture, floor and walls spread far more.
        template_unroll: templates per traced loop step (``fori_loop``'s unroll): more
            compiles longer and lets XLA fuse neighbouring templates' reads; no result changes.
    """

    threshold: float = 0.6
    d_min_m: float = 0.5
    d_max_m: float = 3.0
    edge_m: float = TARGET_EDGE_M
    min_width_ratio: float = 0.60
    min_height_ratio: float = 0.55
    max_size_ratio: float = 1.3
    scale_step: float = 1.2
    min_size_px: int = 8
    min_contrast: float = 0.02
    min_relative_contrast: float = 0.4
    max_depth_spread_m: float = 0.08
    template_unroll: int = 1

    def __post_init__(self) -> None:
        o = "RecognizerConfig"
        check_range(o, "threshold", self.threshold, 0.0, 1.0, lo_open=True)
        check_range(o, "d_min_m", self.d_min_m, 0.0, 100.0)
        check_range(o, "d_max_m", self.d_max_m, 0.0, 100.0, lo_open=True)
        if self.d_min_m >= self.d_max_m:
            raise ConfigError(
                f"{o}.d_min_m = {self.d_min_m} must be below {o}.d_max_m = {self.d_max_m}"
            )
        check_range(o, "edge_m", self.edge_m, 0.0, 10.0, lo_open=True)
        check_range(o, "min_width_ratio", self.min_width_ratio, 0.0, 1.0, lo_open=True)
        check_range(o, "min_height_ratio", self.min_height_ratio, 0.0, 1.0, lo_open=True)
        check_range(o, "max_size_ratio", self.max_size_ratio, 1.0, 10.0)
        check_range(o, "scale_step", self.scale_step, 1.01, 2.0)
        check_range(o, "min_size_px", self.min_size_px, 4, 1024)
        check_range(o, "min_contrast", self.min_contrast, 0.0, 1.0)
        check_range(o, "min_relative_contrast", self.min_relative_contrast, 0.0, 10.0)
        check_range(o, "max_depth_spread_m", self.max_depth_spread_m, 0.0, 100.0, lo_open=True)
        check_range(o, "template_unroll", self.template_unroll, 1, 64)


@pytree_dataclass
class Recognition:
    """The recognizer's output for one frame (leading axes when batched).

    Attributes:
        detected: bool[] score >= threshold.
        score: f32[] best counting NCC (-1 when no placement counted).
        distance_m: f32[] estimated distance (m) from the optical centre to the centre of the
            best match's target (face distance + half an edge; NaN if no placement counted).
        row, col: i32[] pixel of the best match's centre.
        width, height: i32[] size (px) of the best match's template (0 if none counted).
    """

    detected: jax.Array
    score: jax.Array
    distance_m: jax.Array
    row: jax.Array
    col: jax.Array
    width: jax.Array
    height: jax.Array


class Recognizer:
    """Template-bank NCC recognizer for frames of one size and focal length.

    Args:
        config: recognizer settings.
        intrinsics: (fx, fy, cx, cy) of the frames, pixels (square pixels: fx is used).
        width, height: frame size (px).
    """

    def __init__(self, config: RecognizerConfig, intrinsics, width: int, height: int):
        if not isinstance(config, RecognizerConfig):
            raise ConfigError(f"config must be a RecognizerConfig, got {type(config).__name__}")
        self.config = config
        self.intrinsics = np.asarray(intrinsics, np.float32)
        self.width, self.height = int(width), int(height)
        self.bank = template_bank(config, float(self.intrinsics[0]), self.width, self.height)
        self._groups = height_groups(self.bank, config, self.width, self.height)
        fx, fy, cx, cy = self.intrinsics
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        self._ray_norm = np.sqrt(1.0 + ((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2).astype(
            np.float32
        )

    def __call__(self, rgb: jax.Array, depth: jax.Array) -> Recognition:
        """Recognize the target in one frame: rgb f32[H, W, 3], depth f32[H, W] (m)."""
        if rgb.shape != (self.height, self.width, 3) or depth.shape != (self.height, self.width):
            raise ConfigError(
                f"frame shapes rgb {rgb.shape}, depth {depth.shape}; the recognizer was built "
                f"for rgb ({self.height}, {self.width}, 3) and depth ({self.height}, {self.width})"
            )
        c = self.config
        image = gray(rgb)
        fx = float(self.intrinsics[0])
        z = jnp.where(jnp.isfinite(depth), depth, -1.0)
        dist = z * jnp.asarray(self._ray_norm) + 0.5 * c.edge_m  # to the target's centre
        expected = fx * c.edge_m / jnp.maximum(z, 1e-6)  # upright face size at that depth (px)
        in_range = (z > 0) & (dist >= c.d_min_m) & (dist <= c.d_max_m)
        # depth clipped just past the range (no return counts as far): small values keep the
        # float32 integral images exact enough for a variance of 0.08 m squared
        z_far = jnp.where(z > 0, jnp.minimum(z, c.d_max_m + 1.0), c.d_max_m + 1.0)
        z_offset = jnp.mean(z_far)
        sz = integral(z_far - z_offset)
        sz2 = integral((z_far - z_offset) ** 2)
        best = jnp.float32(-1.0)
        best_pix = jnp.int32(0)
        best_size = jnp.zeros(2, jnp.int32)
        offset = jnp.mean(image)
        centred = image - offset  # smaller sums, less cancellation in float32
        h, w = self.height, self.width
        pad = lambda a: jnp.pad(a, ((0, h), (0, w)))  # noqa: E731
        maps = FrameSums(
            s=pad(integral(centred)),
            s2=pad(integral(centred * centred)),
            sz=pad(sz),
            sz2=pad(sz2),
            expected=pad(expected),
            in_range=pad(in_range),
            offset=offset,
        )
        carry = (best, best_pix, best_size)
        for group in self._groups:  # one traced body per band of heights
            carry = self._group_best(maps, group, carry)
        best, best_pix, best_size = carry
        row, col = best_pix // self.width, best_pix % self.width
        found_any = best > -1.0
        return Recognition(
            detected=found_any & (best >= c.threshold),
            score=best,
            distance_m=jnp.where(found_any, dist[row, col], jnp.nan),
            row=row,
            col=col,
            width=jnp.where(found_any, best_size[0], 0),
            height=jnp.where(found_any, best_size[1], 0),
        )

    def _template_best(self, maps: FrameSums, g: TemplateGroup, i: jax.Array):
        """(best counting score or -1, its centre pixel, [w, h]) of template i of group g:
        the same arithmetic as :func:`ncc_map`, on the group's ``rows`` x ``columns`` windows
        (those past the frame's edge for a taller or wider template masked)."""
        c = self.config
        big_h, big_w, ny, nx = self.height, self.width, g.rows, g.columns
        h = jnp.asarray(g.height)[i]
        w = jnp.asarray(g.width)[i]
        rows = jnp.asarray(g.row_edges)[i]
        cols = jnp.asarray(g.col_edges)[i]
        ncc = ncc_scores(
            maps.s, maps.s2, maps.offset, rows, cols, h, w, ny, nx, jnp.asarray(g.t_mean)[i],
            jnp.asarray(g.t_energy)[i], jnp.asarray(g.floor)[i], c.min_relative_contrast,
        )  # fmt: skip

        r0, c0 = h // 2, w // 2  # centre pixel of each window
        e = read_block(maps.expected, r0, c0, ny, nx)
        m_n = (rows[3] - rows[1]).astype(jnp.float32) * (cols[3] - cols[1]).astype(jnp.float32)
        m_sum = box_sums(maps.sz, rows[1], rows[3], cols[1], cols[3], ny, nx)
        m_var = (
            box_sums(maps.sz2, rows[1], rows[3], cols[1], cols[3], ny, nx) / m_n
            - (m_sum / m_n) ** 2
        )
        wf, hf = w.astype(jnp.float32), h.astype(jnp.float32)
        counts = (
            read_block(maps.in_range, r0, c0, ny, nx)
            & (m_var <= c.max_depth_spread_m**2)
            & (wf >= c.min_width_ratio * e)
            & (hf >= c.min_height_ratio * e)
            & (wf <= c.max_size_ratio * e)
            & (hf <= c.max_size_ratio * e)
            & (jnp.arange(ny) <= big_h - h)[:, None]  # the window inside the frame
            & (jnp.arange(nx) <= big_w - w)[None, :]
        )
        top, flat = first_max(jnp.where(counts, ncc, -1.0).reshape(-1))
        pix = (flat // nx + r0) * big_w + (flat % nx + c0)
        return top, pix, jnp.stack([w, h])

    def _group_best(self, maps: FrameSums, g: TemplateGroup, carry):
        """The best so far (score, centre pixel, size) after group g's templates, each taken
        when strictly better than all before it (bank order)."""

        def one(i, carry):
            top, pix, size = self._template_best(maps, g, i)
            best, best_pix, best_size = carry
            better = top > best
            return (
                jnp.where(better, top, best),
                jnp.where(better, pix, best_pix),
                jnp.where(better, size, best_size),
            )

        return jax.lax.fori_loop(
            0, g.count, one, carry, unroll=min(self.config.template_unroll, g.count)
        )


def map_frames(fn, xs):
    """``fn`` over the leading axis of the pytree ``xs`` with ``lax.map`` (one frame at a time).

    For small outputs of the recognizer (a verdict, a pixel) outside the episode loop: XLA on
    the 2-core CPU compiles that as a loop body in about 20 - 35 s, while a top-level or
    batch-of-one ``vmap`` of the full :class:`Recognition` took 2 - 3 minutes (measured).
    """
    return jax.lax.map(fn, xs)
