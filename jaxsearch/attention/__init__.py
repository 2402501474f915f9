"""The paper's attention: AIM saliency, histogram backprojection, fusion, pixels to voxels.

Public functions:

* :func:`aim_saliency` (rgb f32[H, W, 3] or f32[B, H, W, 3] in [0, 1]) -> f32[H, W] / f32[B, H, W]
* :func:`backproject` (image f32[H, W, 3], template f32[h, w, 3]) -> f32[H, W] in [0, 1]
* :class:`Attention`: the whole pipeline for one target, frame -> voxel saliency f32[A] -> the
  belief update :func:`jaxsearch.belief.saliency_update`.

The pipeline is pure JAX (jit / vmap over frames) and needs no MuJoCo: a rendered frame and a
camera's (:meth:`jaxsearch.frame.Frame.from_arrays`) go through the same functions.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.attention import aim as _aim
from jaxsearch.attention import backprojection as _bp
from jaxsearch.attention.aim import aim_saliency
from jaxsearch.attention.backprojection import backproject, target_histogram
from jaxsearch.attention.basis import BASES, basis_path, load_basis
from jaxsearch.attention.fusion import fuse
from jaxsearch.attention.projection import pixel_voxels, voxel_saliency
from jaxsearch.config import AttentionParams, ConfigError, Params, StaticConfig
from jaxsearch.frame import Frame
from jaxsearch.target import TARGET_EDGE_M
from jaxsearch.world import World

PROJECTIONS = ("surface", "point")
"""Rules that give a salient pixel to a voxel (``AttentionConfig.projection``)."""


@dataclasses.dataclass(frozen=True)
class AttentionConfig:
    """Static settings of the pipeline (they fix shapes or loop bounds).

    Attributes:
        aim_bins: histogram bins of AIM's density estimate (see :mod:`jaxsearch.attention.aim`).
        blur_sigma_px: AIM's final Gaussian blur (px).
        hb_bins: backprojection bins per chromaticity channel.
        ratio_histogram: backproject Swain & Ballard's ratio histogram min(M / I, 1) with I the
            frame's own histogram, instead of the model histogram M.
        aim_histogram: how AIM counts its histograms (:data:`jaxsearch.attention.aim.HISTOGRAMS`;
            the same counts every way, only the speed differs).
        projection: how a salient pixel's point finds its voxel (:data:`PROJECTIONS`):
            "surface" (default) the voxel where a target touching the seen surface would be,
            "point" the point's own voxel (the rule before; for ablations);
            :mod:`jaxsearch.attention.projection`.
        target_half_m: the target's half edge (m) for the "surface" rule (default the rendered
            cube's, 0.15 m).
        basis: the shipped AIM filter bank (:data:`jaxsearch.attention.basis.BASES`): "9px"
            (default, 12 filters of 9 x 9 px) or "21px" (32 of 21 x 21 px, the bank before
            issue 24 item 7; for ablations).  ``Attention(filters=...)`` overrides it.
    """

    aim_bins: int = _aim.DEFAULT_BINS
    blur_sigma_px: float = _aim.DEFAULT_BLUR_SIGMA_PX
    hb_bins: int = _bp.DEFAULT_BINS
    ratio_histogram: bool = False
    aim_histogram: str = "auto"
    projection: str = "surface"
    target_half_m: float = TARGET_EDGE_M / 2
    basis: str = "9px"

    def __post_init__(self) -> None:
        if self.projection not in PROJECTIONS:
            raise ConfigError(
                f"AttentionConfig.projection = {self.projection!r}; allowed {PROJECTIONS}"
            )
        if not 0.01 <= self.target_half_m <= 1.0:
            raise ConfigError(
                f"AttentionConfig.target_half_m = {self.target_half_m!r}; allowed [0.01, 1] m"
            )
        if not (isinstance(self.aim_bins, int) and 2 <= self.aim_bins <= 4096):
            raise ConfigError(f"AttentionConfig.aim_bins = {self.aim_bins!r}; allowed [2, 4096]")
        if not 0.0 <= self.blur_sigma_px <= 50.0:
            raise ConfigError(
                f"AttentionConfig.blur_sigma_px = {self.blur_sigma_px!r}; allowed [0, 50]"
            )
        if not (isinstance(self.hb_bins, int) and 2 <= self.hb_bins <= 64):
            raise ConfigError(f"AttentionConfig.hb_bins = {self.hb_bins!r}; allowed [2, 64]")
        if self.basis not in BASES:
            raise ConfigError(f"AttentionConfig.basis = {self.basis!r}; allowed {tuple(BASES)}")
        if self.aim_histogram not in _aim.HISTOGRAMS:
            raise ConfigError(
                f"AttentionConfig.aim_histogram = {self.aim_histogram!r}; allowed {_aim.HISTOGRAMS}"
            )


@dataclasses.dataclass(frozen=True)
class Maps:
    """The pipeline's maps of a frame (or a batch, with a leading axis), each f32[H, W]:
    aim (nats), hb (backprojection of the unmasked image, [0, 1]), mask, conspicuity and
    salient (= conspicuity x mask, what is projected to voxels)."""

    aim: jax.Array
    hb: jax.Array
    mask: jax.Array
    conspicuity: jax.Array
    salient: jax.Array


jax.tree_util.register_dataclass(
    Maps, data_fields=["aim", "hb", "mask", "conspicuity", "salient"], meta_fields=[]
)


class Attention:
    """The attention pipeline for one target.

    Args:
        template: f32[h, w, 3] RGB in [0, 1] (or uint8) image of the target, roughly centred,
            with some background around it (EM separates them).
        config: static settings.
        filters: the AIM filter bank f32[K, P, P, 3] (default: the shipped bank
            ``config.basis``).
    """

    def __init__(self, template, config: AttentionConfig | None = None, filters=None):
        self.config = config or AttentionConfig()
        template = np.asarray(template)
        if template.dtype == np.uint8:
            template = template.astype(np.float32) / 255.0
        shape = template.shape
        if template.ndim != 3 or shape[2] != 3 or min(shape[:2]) < 4:
            raise ValueError(f"template has shape {shape}; expected (h, w, 3) with h, w >= 4")
        _aim.check_unit_range("template", template)
        self.template = jnp.asarray(template, jnp.float32)
        if filters is None:
            filters = load_basis(basis_path(self.config.basis))[0]
        self.filters = jnp.asarray(filters, jnp.float32)
        self.histogram = target_histogram(self.template, self.config.hb_bins)

    def maps(self, rgb: jax.Array, params: AttentionParams) -> Maps:
        """The maps of frames f32[B, H, W, 3] (leading batch axis); traceable."""
        c = self.config
        spectrum = _aim.frozen_spectrum(self.filters, rgb.shape[1], rgb.shape[2])
        aim = _aim.aim_batch(
            rgb, self.filters, c.aim_bins, c.blur_sigma_px, c.aim_histogram, spectrum
        )

        def hb_one(img):
            hist = _bp.ratio_histogram(self.histogram, img) if c.ratio_histogram else self.histogram
            return _bp.backproject_histogram(img, hist)

        hb = jax.vmap(hb_one)(rgb)
        consp, mask, salient = fuse(aim, hb, params)
        return Maps(aim=aim, hb=hb, mask=mask, conspicuity=consp, salient=salient)

    def frame_saliency(
        self,
        frame: Frame,
        world: World,
        params: AttentionParams,
        d_max_m: float | jax.Array,
        max_range_m: float | jax.Array,
    ) -> jax.Array:
        """Saliency f32[A] of the admissible voxels seen in one frame (beyond the recognizer's
        range ``d_max_m``, within the stereo range ``max_range_m``); traceable."""
        salient = self.maps(frame.rgb[None], params).salient[0]
        c = self.config
        half = c.target_half_m if c.projection == "surface" else None
        return voxel_saliency(frame, salient, world, d_max_m, max_range_m, half)


def look_saliency(
    attention: Attention, frame: Frame, world: World, params: Params, config: StaticConfig
) -> jax.Array:
    """Voxel saliency f32[A] of a look's frame for the saliency update: the attention pipeline
    beyond the model's recognition range, within the stereo range (``config.max_range_m``);
    zeros, without computing it, when ``params.attention.enabled`` is False.  Rendered
    episodes and real-robot sessions (``jaxsearch.robot.session``) both call this."""

    def on(fr):
        return attention.frame_saliency(
            fr, world, params.attention, params.model.d_max_m, config.max_range_m
        )

    return jax.lax.cond(
        params.attention.enabled,
        on,
        lambda fr: jnp.zeros((world.num_admissible,), jnp.float32),
        frame,
    )


__all__ = [
    "Attention",
    "AttentionConfig",
    "BASES",
    "AttentionParams",
    "Maps",
    "PROJECTIONS",
    "aim_saliency",
    "backproject",
    "fuse",
    "load_basis",
    "look_saliency",
    "pixel_voxels",
    "target_histogram",
    "voxel_saliency",
]
