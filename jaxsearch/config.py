"""Static configuration and dynamic parameters.

Two kinds of settings, kept apart on purpose:

* :class:`StaticConfig` holds everything that fixes an array shape or a loop bound (voxel size,
  the pan x tilt view grid, action budget, ray-march samples, image size, episode chunk).  It is a
  frozen, hashable dataclass passed to ``jax.jit`` as a static argument; changing it recompiles.
* :class:`Params` is a pytree of scalars (thresholds, detection profiles, costs, p_out prior).  It
  is traced, so it can be changed without recompiling, vmapped over for sweeps, or differentiated.

Everything inside is SI: metres, radians, seconds.  Degrees appear only in the ``*_deg``
convenience constructors used at the user-facing edge.  Defaults come from DESIGN.md section 3
(paper and the authors' released code).

Both kinds validate themselves on construction and raise :class:`ConfigError` naming the field,
the value and the allowed range.  Validation is skipped for traced values (inside jit/vmap).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np


class ConfigError(ValueError):
    """A configuration or parameter value is outside its allowed range."""


def _is_concrete(value: Any) -> bool:
    """True for host numbers / arrays whose value can be checked (not tracers, not sentinels)."""
    if isinstance(value, jax.core.Tracer):
        return False
    return isinstance(value, (bool, int, float, np.ndarray, np.generic, jax.Array))


def _check_range(
    owner: str,
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise ConfigError unless every element of ``value`` lies in the interval [lo, hi]."""
    if not _is_concrete(value):
        return
    arr = np.asarray(value, dtype=np.float64)
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    interval = f"{left}{lo}, {hi}{right}"
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{owner}.{name} = {value!r} must be finite; allowed range {interval}")
    bad_lo = np.any(arr <= lo) if lo_open else np.any(arr < lo)
    bad_hi = np.any(arr >= hi) if hi_open else np.any(arr > hi)
    if bad_lo or bad_hi:
        raise ConfigError(f"{owner}.{name} = {value!r} is out of range; allowed {interval}")


def pytree_dataclass(cls):
    """Frozen dataclass registered as a JAX pytree whose fields are all data (traced) leaves."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


# --------------------------------------------------------------------------------------------
# Dynamic parameters (pytrees)
# --------------------------------------------------------------------------------------------


@pytree_dataclass
class DetectionProfile:
    """Detection function b(c, f) inside the influence range, as documented in ``sensor.py``.

    b = b_max * g(d; d_plateau_m, sigma_d_m) * g(alpha; alpha_plateau_rad, sigma_alpha_rad)
    for voxels inside the frustum, inside [d_min_m, d_max_m] and not occluded; 0 elsewhere.
    g(x; x0, s) = 1 for x <= x0 and exp(-(x - x0)^2 / (2 s^2)) beyond (C1-smooth at x0).

    d is the camera-to-voxel distance (m); alpha the angle off the optical axis (rad).
    """

    b_max: Any = 0.95
    d_min_m: Any = 0.5
    d_max_m: Any = 3.0
    d_plateau_m: Any = 1.5
    sigma_d_m: Any = 1.5
    alpha_plateau_rad: Any = math.radians(10.0)
    sigma_alpha_rad: Any = math.radians(25.0)

    def __post_init__(self) -> None:
        o = "DetectionProfile"
        _check_range(o, "b_max", self.b_max, 0.0, 1.0, lo_open=True)
        _check_range(o, "d_min_m", self.d_min_m, 0.0, 100.0)
        _check_range(o, "d_max_m", self.d_max_m, 0.0, 100.0, lo_open=True)
        _check_range(o, "d_plateau_m", self.d_plateau_m, 0.0, 100.0)
        _check_range(o, "sigma_d_m", self.sigma_d_m, 0.0, 100.0, lo_open=True)
        _check_range(o, "alpha_plateau_rad", self.alpha_plateau_rad, 0.0, math.pi)
        _check_range(o, "sigma_alpha_rad", self.sigma_alpha_rad, 0.0, math.pi, lo_open=True)
        if _is_concrete(self.d_min_m) and _is_concrete(self.d_max_m):
            if float(np.max(self.d_min_m)) >= float(np.min(self.d_max_m)):
                raise ConfigError(
                    f"DetectionProfile.d_min_m = {self.d_min_m!r} must be below "
                    f"DetectionProfile.d_max_m = {self.d_max_m!r}"
                )


@pytree_dataclass
class AttentionParams:
    """Dynamic parameters of the attention pipeline (``jaxsearch.attention``); all traced, so
    they can be swept or differentiated.

    Attributes:
        enabled: the on/off switch of attention in episodes (after each unsuccessful look the
            frame goes through AIM, backprojection and the saliency update; each look costs
            ``Params.saliency_time_s`` more).  Off by default (the Ye & Tsotsos baseline).
        mask_quantile: AIM is thresholded at this quantile to the salient mask (paper: 0.8, the
            80th percentile; released code 0.95). Range (0, 1).
        aim_weight, hb_weight: conspicuity = aim_weight * AIM + hb_weight * HB (paper 0.4 / 0.6).
            Each in [0, 1].
        kappa: the saliency update p(c) <- p(c) (1 + kappa s(c)), renormalized with p_out: a
            voxel of saliency 1 is believed (1 + kappa) times as likely to hold the target as
            before. Range [0, 1e4].
        mask_sharpness: 0 (default) thresholds AIM with a hard step; s > 0 uses the smooth mask
            sigmoid(s * (AIM - threshold)) on the normalized AIM (for gradients through the
            quantile). Range [0, 1e6].
    """

    enabled: Any = False
    mask_quantile: Any = 0.8
    aim_weight: Any = 0.4
    hb_weight: Any = 0.6
    kappa: Any = 20.0
    mask_sharpness: Any = 0.0

    def __post_init__(self) -> None:
        o = "AttentionParams"
        _check_range(o, "mask_quantile", self.mask_quantile, 0.0, 1.0, lo_open=True, hi_open=True)
        _check_range(o, "aim_weight", self.aim_weight, 0.0, 1.0)
        _check_range(o, "hb_weight", self.hb_weight, 0.0, 1.0)
        _check_range(o, "kappa", self.kappa, 0.0, 1e4)
        _check_range(o, "mask_sharpness", self.mask_sharpness, 0.0, 1e6)


@pytree_dataclass
class Params:
    """Dynamic (traced) parameters of the search model and of the simulated truth.

    Attributes:
        theta_move: move when the best remaining view at this position covers less probability
            than this (paper: 0.05). Range [0, 1].
        p_out: prior probability that the target is outside the search region. Range [0, 1).
        model: the detection function the robot believes (used for planning and updates).
        truth: the detection function the simulated world applies (ground truth draws).
        facing_limit_rad: the recognizer fires only when the target's front faces the camera
            within this angle (paper: 45 degrees). Truth only.
        look_time_s: capture + recognition + bookkeeping per look (Table I: ~64 s).
        saliency_time_s: extra time per look when attention is on (Table I: ~1.2 s).
        pan_time_s_per_rad, tilt_time_s_per_rad: pan-tilt slew cost; the axes move together,
            so a slew costs max(|dpan| * pan rate, |dtilt| * tilt rate). Released code: 0.027 s/deg.
        speed_m_per_s: robot travel speed (released code: 0.35 m/s).
        move_by_cost: where-to-move switch. False (paper): the position with the most probability
            in the union of its views' influence ranges. True: that probability divided by
            (travel time + look_time_s).
        attention: the attention pipeline's parameters and on/off switch (rendered mode).
    """

    theta_move: Any = 0.05
    p_out: Any = 0.05
    model: DetectionProfile = dataclasses.field(default_factory=DetectionProfile)
    truth: DetectionProfile = dataclasses.field(default_factory=DetectionProfile)
    facing_limit_rad: Any = math.radians(45.0)
    look_time_s: Any = 64.0
    saliency_time_s: Any = 1.2
    pan_time_s_per_rad: Any = 0.027 * 180.0 / math.pi
    tilt_time_s_per_rad: Any = 0.027 * 180.0 / math.pi
    speed_m_per_s: Any = 0.35
    move_by_cost: Any = False
    attention: AttentionParams = dataclasses.field(default_factory=AttentionParams)

    def __post_init__(self) -> None:
        o = "Params"
        _check_range(o, "theta_move", self.theta_move, 0.0, 1.0)
        _check_range(o, "p_out", self.p_out, 0.0, 1.0, hi_open=True)
        _check_range(o, "facing_limit_rad", self.facing_limit_rad, 0.0, math.pi)
        _check_range(o, "look_time_s", self.look_time_s, 0.0, 1e6, lo_open=True)
        _check_range(o, "saliency_time_s", self.saliency_time_s, 0.0, 1e6)
        _check_range(o, "pan_time_s_per_rad", self.pan_time_s_per_rad, 0.0, 1e6)
        _check_range(o, "tilt_time_s_per_rad", self.tilt_time_s_per_rad, 0.0, 1e6)
        _check_range(o, "speed_m_per_s", self.speed_m_per_s, 0.0, 100.0, lo_open=True)

    def replace(self, **changes: Any) -> Params:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------------------------
# Static configuration (hashable; fixes shapes)
# --------------------------------------------------------------------------------------------


def _inclusive_range_deg(lo: float, hi: float, step: float) -> tuple[float, ...]:
    """Angles lo, lo+step, ... <= hi, in radians."""
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return tuple(math.radians(lo + i * step) for i in range(n))


SCORE_PRECISIONS = ("highest", "tf32x3", "bf16x3", "bf16x6")
SCORE_KERNELS = ("xla", "pallas", "pallas_interpret")
KERNEL_PRECISIONS = ("highest", "tf32x3", "bf16x3")  # the precisions the Pallas kernel has


@dataclasses.dataclass(frozen=True)
class StaticConfig:
    """Shape-setting configuration (a static argument of every jitted entry point).

    Attributes:
        voxel_size_m: edge of the cubic voxels (paper: 0.05 m).
        pan_rad, tilt_rad: the candidate view grid, relative to the robot heading (released
            code: pan -158..158 step 35 deg, tilt -20..30 step 20 deg -> 10 x 3 = 30 views).
        fov_h_rad, fov_v_rad: full horizontal / vertical field of view (66 x 50 deg).
        camera_height_m: height of the pan-tilt centre, which is also the optical centre (0.72 m).
        max_range_m: longest ray ever marched (stereo range, 5 m); every d_max_m must be <= it.
        max_actions: action budget per episode (looks).
        robot_radius_m: floor-map inflation (0.35 m).
        robot_height_m: obstacles below this height block the robot's floor map.
        position_spacing_m: lattice spacing of candidate robot positions on the free floor.
        support_band_m: a free voxel is target-admissible when a supporting surface (an occupied
            voxel or the floor) lies at most this far below its centre.
        target_height_band_m: admissible voxel centres lie within this height band.
        image_width, image_height: frame size for rendered mode (issue 3).
        episode_chunk: episodes vmapped together inside one call (bounds memory).
        placement: "findable" (default): targets are placed where the truth can detect them from
            some position and view (as a person placing the target for a study would);
            "uniform": any admissible voxel and yaw.
        placement_tries: draws tried per episode for "findable" placement.
        score_tile: episodes per tile of the grouped scoring (planner.score_episodes).
        score_tiles_at_once: tiles scored together, vectorized (0 = all; 1 = a loop that skips
            empty tiles, best on a CPU; planner.score_episodes).
        view_layout: how ``episode.view_tables`` stores the view geometry: "dense" (P x
            (2V + P + 1) x A f32 blocks, one product per decision), "sparse" (only the voxels each
            view can see, 2-7% of them, gathered per decision: far less memory, about the same
            speed on a CPU, slower on a GPU; BENCHMARKS.md) or "auto" (default: dense while
            the blocks take at most ``dense_tables_max_bytes``, else sparse).  Decisions are the
            same in every layout (tested).
        dense_tables_max_bytes: the "auto" layout's limit (default 2 GiB).
        score_precision: the arithmetic of the scoring products (``SCORE_PRECISIONS``):
            "highest" (default; float32, every device), or a GPU tensor-core split that keeps
            near-float32 accuracy: "tf32x3" (three TF32 products; scores within 2e-6 of
            float32), "bf16x6" (six bfloat16 products; the same) or "bf16x3" (three; within
            5e-5).  The splits exist only on a GPU, and pay only with ``score_tiles_at_once=0``
            (BENCHMARKS.md).
        score_kernel: what computes the dense scoring products (``SCORE_KERNELS``): "xla"
            (default) or "pallas", a GPU kernel that reads each tile's beliefs straight from the
            batch (:mod:`jaxsearch.tile_kernel`; dense tables; precision "highest", "tf32x3" or
            "bf16x3"; inside the loop the beliefs and tables are padded to a multiple of 64
            voxels, invisibly to the caller).  With "bf16x3" it streamed 1.96x the default's
            looks/s on an H100 (office; in float32 it is slower than XLA: BENCHMARKS.md).
            "pallas_interpret" runs the same kernel in Pallas's interpreter on any backend,
            slowly: for tests.
    """

    voxel_size_m: float = 0.05
    pan_rad: tuple[float, ...] = _inclusive_range_deg(-158.0, 158.0, 35.0)
    tilt_rad: tuple[float, ...] = _inclusive_range_deg(-20.0, 30.0, 20.0)
    fov_h_rad: float = math.radians(66.0)
    fov_v_rad: float = math.radians(50.0)
    camera_height_m: float = 0.72
    max_range_m: float = 5.0
    max_actions: int = 60
    robot_radius_m: float = 0.35
    robot_height_m: float = 1.0
    position_spacing_m: float = 1.0
    support_band_m: float = 0.25
    target_height_band_m: tuple[float, float] = (0.05, 1.9)
    image_width: int = 160
    image_height: int = 120
    episode_chunk: int = 256
    placement: str = "findable"
    placement_tries: int = 32
    score_tile: int = 128
    score_tiles_at_once: int = 1
    view_layout: str = "auto"
    dense_tables_max_bytes: int = 2 << 30
    score_precision: str = "highest"
    score_kernel: str = "xla"

    def __post_init__(self) -> None:
        o = "StaticConfig"
        _check_range(o, "voxel_size_m", self.voxel_size_m, 0.005, 1.0)
        if len(self.pan_rad) < 1 or len(self.tilt_rad) < 1:
            raise ConfigError(f"{o}.pan_rad and {o}.tilt_rad need at least one angle each")
        _check_range(o, "pan_rad", np.asarray(self.pan_rad), -math.pi, math.pi)
        _check_range(o, "tilt_rad", np.asarray(self.tilt_rad), -math.pi / 2, math.pi / 2)
        _check_range(o, "fov_h_rad", self.fov_h_rad, 0.0, math.pi, lo_open=True, hi_open=True)
        _check_range(o, "fov_v_rad", self.fov_v_rad, 0.0, math.pi, lo_open=True, hi_open=True)
        _check_range(o, "camera_height_m", self.camera_height_m, 0.0, 10.0, lo_open=True)
        _check_range(o, "max_range_m", self.max_range_m, 0.0, 100.0, lo_open=True)
        _check_range(o, "max_actions", self.max_actions, 1, 100_000)
        _check_range(o, "robot_radius_m", self.robot_radius_m, 0.0, 10.0)
        _check_range(o, "robot_height_m", self.robot_height_m, 0.0, 10.0)
        _check_range(o, "position_spacing_m", self.position_spacing_m, 0.05, 100.0)
        _check_range(o, "support_band_m", self.support_band_m, 0.0, 10.0)
        lo, hi = self.target_height_band_m
        if not lo < hi:
            raise ConfigError(
                f"{o}.target_height_band_m = {self.target_height_band_m!r} needs lo < hi"
            )
        _check_range(o, "image_width", self.image_width, 8, 8192)
        _check_range(o, "image_height", self.image_height, 8, 8192)
        _check_range(o, "episode_chunk", self.episode_chunk, 1, 1 << 20)
        if self.placement not in ("findable", "uniform"):
            raise ConfigError(
                f"{o}.placement = {self.placement!r}; allowed 'findable' or 'uniform'"
            )
        _check_range(o, "placement_tries", self.placement_tries, 1, 4096)
        _check_range(o, "score_tile", self.score_tile, 1, 4096)
        _check_range(o, "score_tiles_at_once", self.score_tiles_at_once, 0, 1 << 20)
        if self.view_layout not in ("auto", "sparse", "dense"):
            raise ConfigError(
                f"{o}.view_layout = {self.view_layout!r}; allowed 'auto', 'sparse' or 'dense'"
            )
        _check_range(o, "dense_tables_max_bytes", self.dense_tables_max_bytes, 0, 1 << 50)
        if self.score_precision not in SCORE_PRECISIONS:
            allowed = ", ".join(repr(x) for x in SCORE_PRECISIONS)
            raise ConfigError(f"{o}.score_precision = {self.score_precision!r}; allowed {allowed}")
        if self.score_kernel not in SCORE_KERNELS:
            allowed = ", ".join(repr(x) for x in SCORE_KERNELS)
            raise ConfigError(f"{o}.score_kernel = {self.score_kernel!r}; allowed {allowed}")
        if self.score_kernel != "xla":
            if self.view_layout == "sparse":
                raise ConfigError(
                    f"{o}.score_kernel = {self.score_kernel!r} needs dense tables; "
                    f"{o}.view_layout = 'sparse' (allowed with it: 'auto' or 'dense')"
                )
            if self.score_precision not in KERNEL_PRECISIONS:
                allowed = ", ".join(repr(x) for x in KERNEL_PRECISIONS)
                raise ConfigError(
                    f"{o}.score_precision = {self.score_precision!r} with "
                    f"score_kernel = {self.score_kernel!r}; allowed {allowed}"
                )
        for name in (
            "max_actions",
            "image_width",
            "image_height",
            "episode_chunk",
            "placement_tries",
            "score_tile",
            "score_tiles_at_once",
            "dense_tables_max_bytes",
        ):
            if not isinstance(getattr(self, name), int):
                raise ConfigError(f"{o}.{name} must be an int, got {getattr(self, name)!r}")

    @property
    def num_views(self) -> int:
        """V = number of pan angles x number of tilt angles."""
        return len(self.pan_rad) * len(self.tilt_rad)

    @property
    def ray_samples(self) -> int:
        """Samples per occlusion ray: spacing at most half a voxel over max_range_m."""
        return int(math.ceil(self.max_range_m / (0.5 * self.voxel_size_m)))

    def view_angles(self) -> np.ndarray:
        """f32[V, 2]: (pan, tilt) in rad of each view; view v = i_pan * n_tilt + i_tilt."""
        pans, tilts = np.meshgrid(
            np.asarray(self.pan_rad), np.asarray(self.tilt_rad), indexing="ij"
        )
        return np.stack([pans.ravel(), tilts.ravel()], axis=-1).astype(np.float32)

    def replace(self, **changes: Any) -> StaticConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def check_compatible(config: StaticConfig, params: Params) -> None:
    """Cross-checks between static config and concrete params (skipped for traced params)."""
    for name in ("model", "truth"):
        d_max = getattr(params, name).d_max_m
        if _is_concrete(d_max) and float(np.max(d_max)) > config.max_range_m:
            raise ConfigError(
                f"Params.{name}.d_max_m = {d_max!r} exceeds StaticConfig.max_range_m = "
                f"{config.max_range_m}; allowed (0, {config.max_range_m}]"
            )


def params_to_dict(params: Params) -> dict[str, Any]:
    """Plain nested dict of a concrete Params (for JSON records)."""

    def conv(x: Any) -> Any:
        if dataclasses.is_dataclass(x):
            return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
        arr = np.asarray(x)
        return arr.item() if arr.ndim == 0 else arr.tolist()

    return conv(params)


def config_to_dict(config: StaticConfig) -> dict[str, Any]:
    """Plain dict of a StaticConfig (for JSON records)."""
    out = dataclasses.asdict(config)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


def config_from_dict(raw: dict[str, Any]) -> StaticConfig:
    """The StaticConfig of :func:`config_to_dict`'s output (lists back to tuples); unknown
    fields raise ConfigError naming them."""
    names = {f.name for f in dataclasses.fields(StaticConfig)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise ConfigError(f"unknown StaticConfig field(s) {unknown}")
    return StaticConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})


def params_from_dict(raw: dict[str, Any]) -> Params:
    """The Params of :func:`params_to_dict`'s output; unknown fields raise ConfigError."""
    nested = {"model": DetectionProfile, "truth": DetectionProfile, "attention": AttentionParams}

    def build(cls, values: dict[str, Any], where: str):
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(f"unknown {where} field(s) {unknown}")
        return cls(**values)

    parts = {k: build(nested[k], v, f"Params.{k}") if k in nested else v for k, v in raw.items()}
    return build(Params, parts, "Params")
