"""Configuration: what sets the model's shapes, and how a run executes.

Three kinds of settings, kept apart on purpose:

* :class:`StaticConfig` holds what fixes the model's array shapes and loop bounds (voxel size,
  the pan angles of the view grid, action budget, image size, placement draws).  A frozen, hashable
  dataclass, passed to ``jax.jit`` as a static argument; changing it recompiles.
* :class:`~jaxsearch.params.Params` (re-exported here) holds the model's values: a traced pytree,
  vmapped for sweeps and differentiated for tuning; the view grid's tilt angles and the camera
  height are among them (``Params.view``), so :func:`view_angles` needs both.
* :class:`ExecOptions` holds how a run executes (episodes in flight, the scoring's tiles, kernel
  and arithmetic, the view tables' layout, rendered frames per batch).  Static like
  StaticConfig, but it never changes a decision beyond float tolerance: results record it, and
  every option is tested to give the same episodes.

Everything inside is SI: metres, radians, seconds.  Each class validates itself on construction
and raises :class:`~jaxsearch.errors.ConfigError` naming the field, the value and the range.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from jaxsearch.errors import ConfigError, check_range, is_concrete
from jaxsearch.params import (
    AttentionParams,
    DetectionProfile,
    Params,
    ViewGeometry,
    num_views,
    params_from_dict,
    params_to_dict,
    view_angles,
)

__all__ = [
    "AttentionParams",
    "DEFAULT_OPTIONS",
    "ConfigError",
    "DetectionProfile",
    "ExecOptions",
    "Params",
    "StaticConfig",
    "ViewGeometry",
    "check_compatible",
    "config_from_dict",
    "config_to_dict",
    "options_from_dict",
    "options_to_dict",
    "params_from_dict",
    "params_to_dict",
    "num_views",
    "view_angles",
]


def _inclusive_range_deg(lo: float, hi: float, step: float) -> tuple[float, ...]:
    """Angles lo, lo+step, ... <= hi, in radians."""
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return tuple(math.radians(lo + i * step) for i in range(n))


PLACEMENTS = ("findable", "uniform", "study")
"""Where episodes place their targets (``StaticConfig.placement``)."""

SALIENCY_RULES = ("max", "product")
"""How attention's saliency raises the belief over a search (``StaticConfig.saliency_rule``)."""

BOUNDARIES = ("known", "unknown")
"""Whether the robot knows the search region's boundaries (``StaticConfig.boundaries``)."""


def _check_ints(owner: str, obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{owner}.{name} must be an int, got {value!r}")


def _check_choice(owner: str, name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        names = ", ".join(repr(x) for x in allowed)
        raise ConfigError(f"{owner}.{name} = {value!r}; allowed {names}")


@dataclasses.dataclass(frozen=True)
class StaticConfig:
    """Shape-setting configuration of the model (a static argument of every jitted entry point).

    Attributes:
        voxel_size_m: edge of the cubic voxels (paper: 0.05 m).
        pan_rad: the view grid's pan angles, relative to the robot heading (released code:
            -158..158 step 35 deg, 10 angles); its tilt angles are ``Params.view.tilt_rad``
            (released code: -20..30 step 20 deg, 3 angles -> 30 views), and so is the camera
            height (:class:`~jaxsearch.params.ViewGeometry`: values, traced).
        fov_h_rad, fov_v_rad: full horizontal / vertical field of view (66 x 50 deg).
        max_range_m: longest ray ever marched (stereo range, 5 m); every d_max_m must be <= it.
        max_actions: action budget per episode (looks).
        robot_radius_m: floor-map inflation (0.35 m).
        robot_height_m: obstacles below this height block the robot's floor map.
        position_spacing_m: lattice spacing of candidate robot positions on the free floor.
        support_band_m: a free voxel is target-admissible when a supporting surface (an occupied
            voxel or the floor) lies at most this far below its centre.
        target_height_band_m: admissible voxel centres lie within this height band.
        image_width, image_height: frame size for rendered mode.
        placement: where targets are placed (:data:`PLACEMENTS`): "findable" (default) any
            voxel where the target fits, at any yaw, such that the truth can detect it from some
            position and view; "uniform" any voxel and yaw; "study" as a person setting up a
            search study would (:mod:`jaxsearch.sim.placement`): on furniture tops or on the
            floor near walls and furniture, the coded front turned towards the room, findable.
        placement_tries: draws tried per episode for "findable" and "study" placement (the
            first one the truth can detect is kept).
        study_top_share: "study" placement: the share of targets put on furniture tops (the
            rest on the floor; all in one class when the scene has no site of the other).
        study_yaw_spread_rad: "study" placement: the front's yaw is uniform within this much
            of the direction towards the room (+- 30 deg).
        study_wall_gap_m: "study" placement: a floor site's cube is at most this far (m) from
            a wall or a piece of furniture.
        saliency_rule: how attention raises the belief over a search (:data:`SALIENCY_RULES`):
            "max" (default) each voxel by the largest saliency any frame has given it, once
            (:func:`jaxsearch.belief.saliency_update_bounded`: a spot seen again is not raised
            again, so a voxel gains at most the factor 1 + kappa); "product" by every frame's
            saliency again (:func:`jaxsearch.belief.saliency_update`, the rule before, whose
            factors compound without bound; for ablations).  Static: "max" carries each
            episode's f32[A] evidence in its state.
        boundaries: whether the robot knows the search region (:data:`BOUNDARIES`): "known"
            (default; the paper's section II) or "unknown" (section V, :mod:`jaxsearch.boundaries`):
            the robot maps the obstacles as it looks, its region is the union of its viewing
            spheres (``Params.viewing_radius_m``) that known free space connects it to, and it
            moves only through known free space.  Static: it adds per-episode map state.
        primary_scan_looks: unknown boundaries: the most looks of the primary scan at the start
            position, before the look-move loop (paper: up to 12); 0 for none.
        near_field_m: unknown boundaries: the robot knows the voxels within this horizontal
            distance (m) of where it stands, from the floor to ``robot_height_m`` (its body and
            the floor below the camera's lowest ray, which meets the floor 0.72 m out at the
            defaults; a real robot's sonar ring or bumpers).
    """

    voxel_size_m: float = 0.05
    pan_rad: tuple[float, ...] = _inclusive_range_deg(-158.0, 158.0, 35.0)
    fov_h_rad: float = math.radians(66.0)
    fov_v_rad: float = math.radians(50.0)
    max_range_m: float = 5.0
    max_actions: int = 60
    robot_radius_m: float = 0.35
    robot_height_m: float = 1.0
    position_spacing_m: float = 1.0
    support_band_m: float = 0.25
    target_height_band_m: tuple[float, float] = (0.05, 1.9)
    image_width: int = 160
    image_height: int = 120
    placement: str = "findable"
    placement_tries: int = 32
    study_top_share: float = 0.5
    study_yaw_spread_rad: float = math.radians(30.0)
    study_wall_gap_m: float = 0.5
    saliency_rule: str = "max"
    boundaries: str = "known"
    primary_scan_looks: int = 12
    near_field_m: float = 0.75

    def __post_init__(self) -> None:
        o = "StaticConfig"
        check_range(o, "voxel_size_m", self.voxel_size_m, 0.005, 1.0)
        if len(self.pan_rad) < 1:
            raise ConfigError(f"{o}.pan_rad needs at least one angle")
        check_range(o, "pan_rad", np.asarray(self.pan_rad), -math.pi, math.pi)
        check_range(o, "fov_h_rad", self.fov_h_rad, 0.0, math.pi, lo_open=True, hi_open=True)
        check_range(o, "fov_v_rad", self.fov_v_rad, 0.0, math.pi, lo_open=True, hi_open=True)
        check_range(o, "max_range_m", self.max_range_m, 0.0, 100.0, lo_open=True)
        check_range(o, "max_actions", self.max_actions, 1, 100_000)
        check_range(o, "robot_radius_m", self.robot_radius_m, 0.0, 10.0)
        check_range(o, "robot_height_m", self.robot_height_m, 0.0, 10.0)
        check_range(o, "position_spacing_m", self.position_spacing_m, 0.05, 100.0)
        check_range(o, "support_band_m", self.support_band_m, 0.0, 10.0)
        lo, hi = self.target_height_band_m
        if not lo < hi:
            raise ConfigError(
                f"{o}.target_height_band_m = {self.target_height_band_m!r} needs lo < hi"
            )
        check_range(o, "image_width", self.image_width, 8, 8192)
        check_range(o, "image_height", self.image_height, 8, 8192)
        _check_choice(o, "placement", self.placement, PLACEMENTS)
        check_range(o, "placement_tries", self.placement_tries, 1, 4096)
        check_range(o, "study_top_share", self.study_top_share, 0.0, 1.0)
        check_range(o, "study_yaw_spread_rad", self.study_yaw_spread_rad, 0.0, math.pi)
        check_range(o, "study_wall_gap_m", self.study_wall_gap_m, 0.0, 10.0)
        _check_choice(o, "saliency_rule", self.saliency_rule, SALIENCY_RULES)
        _check_choice(o, "boundaries", self.boundaries, BOUNDARIES)
        check_range(o, "primary_scan_looks", self.primary_scan_looks, 0, 100_000)
        check_range(o, "near_field_m", self.near_field_m, 0.0, 10.0)
        ints = ("max_actions", "image_width", "image_height", "placement_tries")
        _check_ints(o, self, ints + ("primary_scan_looks",))

    @property
    def ray_samples(self) -> int:
        """Samples per occlusion ray: spacing at most half a voxel over max_range_m."""
        return int(math.ceil(self.max_range_m / (0.5 * self.voxel_size_m)))

    def replace(self, **changes: Any) -> StaticConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


SCORE_PRECISIONS = ("highest", "bf16x3")
SCORE_KERNELS = ("xla", "pallas", "pallas_interpret")
VIEW_LAYOUTS = ("auto", "dense", "sparse")


@dataclasses.dataclass(frozen=True)
class ExecOptions:
    """How a run executes (a static argument like StaticConfig); no option changes a decision
    beyond float tolerance, and each is tested to give the same episodes.

    Attributes:
        slots: episodes in flight at once (``jaxsearch.sim.run_stream``): a finished slot takes
            the next episode.  Bounds the memory of a call (default 256).
        score_tile: episodes per tile of the grouped scoring (``planner.score_episodes``), or
            "auto" (default): chosen from the batch, the positions and the backend
            (``planner.score_tile``: 8 or 32 on a CPU, 128 on a GPU; BENCHMARKS.md).  The
            tile groups rows, each row's product is its own: the four-device test, whose
            per-device batches take other tiles, checks that the rows keep their bits.
        view_layout: how the view tables are stored (``jaxsearch.sim.view_tables``): "dense"
            (P x (2V + P + 1) x A f32 blocks, one product per decision), "sparse" (only the
            voxels each view can see, 2-7% of them: far less memory, about the same speed on a
            CPU, slower on a GPU) or "auto" (default: dense while the blocks take at most
            ``dense_tables_max_bytes``, else sparse).
        dense_tables_max_bytes: the "auto" layout's limit (default 2 GiB).
        score_kernel: what computes the dense scoring products: "xla" (default) or "pallas", a
            GPU kernel that reads each tile's beliefs straight from the batch and applies the
            previous miss's eq. (2) as it reads (:mod:`jaxsearch.tile_kernel`; dense tables).
            "pallas_interpret" runs the same kernel in Pallas's interpreter on any backend,
            slowly: for tests and debugging off a GPU.
        score_precision: the arithmetic of the scoring products: "highest" (float32, every
            device) or "bf16x3" (three bfloat16 tensor-core products, scores within 5e-5 of
            float32; a GPU only, where it is what makes the Pallas kernel fast).
        kernel_lanes: belief rows per program of the Pallas kernel (a power of two >= 16).
        kernel_voxel_splits: programs per lane group, each over a share of the voxels.
        kernel_num_warps: Triton warps per program; None: one per 16 lanes.
        kernel_num_stages: Triton's software pipelining stages of a program's loop.
        refill_rows: rows per scatter when finished slots are refilled (0: a select over every
            slot); None: 0 on the CPU (XLA fuses the select there), 256 elsewhere.
        collect_when_ended: collect finished episodes only in iterations where one ended (a
            ``lax.cond``); None: on the CPU only (on a GPU the cond's predicate costs a
            device-to-host copy per iteration).
        frames_per_iteration: rendered mode: the most frames rendered per loop iteration (other
            lookers wait an iteration); None: every slot.
        frames_per_batch: rendered mode: frames rendered together; None: 2 on a CPU, 128
            elsewhere (at most ``frames_per_iteration``; ``jaxsearch.rendered.FRAMES_PER_BATCH``).
    """

    slots: int = 256
    score_tile: int | str = "auto"
    view_layout: str = "auto"
    dense_tables_max_bytes: int = 2 << 30
    score_kernel: str = "xla"
    score_precision: str = "highest"
    kernel_lanes: int = 128
    kernel_voxel_splits: int = 8
    kernel_num_warps: int | None = None
    kernel_num_stages: int = 3
    refill_rows: int | None = None
    collect_when_ended: bool | None = None
    frames_per_iteration: int | None = None
    frames_per_batch: int | None = None

    def __post_init__(self) -> None:
        o = "ExecOptions"
        _check_ints(
            o,
            self,
            ("slots", "dense_tables_max_bytes", "kernel_lanes")
            + ("kernel_voxel_splits", "kernel_num_stages"),
        )
        check_range(o, "slots", self.slots, 1, 1 << 20)
        if self.score_tile != "auto":
            _check_ints(o, self, ("score_tile",))
            check_range(o, "score_tile", self.score_tile, 1, 4096)
        _check_choice(o, "view_layout", self.view_layout, VIEW_LAYOUTS)
        check_range(o, "dense_tables_max_bytes", self.dense_tables_max_bytes, 0, 1 << 50)
        _check_choice(o, "score_kernel", self.score_kernel, SCORE_KERNELS)
        _check_choice(o, "score_precision", self.score_precision, SCORE_PRECISIONS)
        lanes = self.kernel_lanes
        if lanes < 16 or lanes & (lanes - 1):
            raise ConfigError(f"{o}.kernel_lanes = {lanes}; allowed a power of two >= 16")
        check_range(o, "kernel_voxel_splits", self.kernel_voxel_splits, 1, 1024)
        check_range(o, "kernel_num_stages", self.kernel_num_stages, 1, 8)
        for name in ("kernel_num_warps", "refill_rows", "frames_per_iteration", "frames_per_batch"):
            value = getattr(self, name)
            if value is not None:
                if not isinstance(value, int) or isinstance(value, bool):
                    raise ConfigError(f"{o}.{name} must be an int or None, got {value!r}")
                check_range(o, name, value, 0 if name == "refill_rows" else 1, 1 << 20)
        if self.collect_when_ended not in (None, True, False):
            raise ConfigError(
                f"{o}.collect_when_ended = {self.collect_when_ended!r}; allowed None, True, False"
            )
        k, b = self.frames_per_iteration, self.frames_per_batch
        if k is not None and b is not None and b > k:
            raise ConfigError(f"{o}.frames_per_batch = {b} must be <= frames_per_iteration = {k}")
        if self.score_kernel != "xla" and self.view_layout == "sparse":
            raise ConfigError(
                f"{o}.score_kernel = {self.score_kernel!r} needs dense tables; "
                f"{o}.view_layout = 'sparse' (allowed with it: 'auto' or 'dense')"
            )

    def replace(self, **changes: Any) -> ExecOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


DEFAULT_OPTIONS = ExecOptions()
"""How runs execute unless told otherwise: XLA in float32, every backend."""


def check_compatible(config: StaticConfig, params: Params) -> None:
    """Cross-checks between static config and concrete params (skipped for traced params)."""
    looks = config.primary_scan_looks
    if looks > num_views(config, params):
        raise ConfigError(
            f"StaticConfig.primary_scan_looks = {looks} exceeds the {num_views(config, params)} "
            f"views (pan_rad x Params.view.tilt_rad); allowed [0, {num_views(config, params)}]"
        )
    for name in ("model", "truth"):
        d_max = getattr(params, name).d_max_m
        if is_concrete(d_max) and float(np.max(np.asarray(d_max))) > config.max_range_m:
            raise ConfigError(
                f"Params.{name}.d_max_m = {d_max!r} exceeds StaticConfig.max_range_m = "
                f"{config.max_range_m}; allowed (0, {config.max_range_m}]"
            )


def _to_dict(obj: Any) -> dict[str, Any]:
    out = dataclasses.asdict(obj)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


def _from_dict(cls, raw: dict[str, Any], ignore: tuple[str, ...] = ()) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - names - set(ignore))
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} field(s) {unknown}")
    kept = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items() if k in names}
    return cls(**kept)


def config_to_dict(config: StaticConfig) -> dict[str, Any]:
    """Plain dict of a StaticConfig (for JSON records)."""
    return _to_dict(config)


# execution fields that StaticConfig held before ExecOptions (records written then still load;
# none of them changes a decision)
_FORMER_EXEC_FIELDS = (
    "episode_chunk",
    "score_tile",
    "score_tiles_at_once",
    "view_layout",
    "dense_tables_max_bytes",
    "score_precision",
    "score_kernel",
)


# view geometry that StaticConfig held before Params.view (records written then, always with
# these defaults, still load; other values name where they went)
_FORMER_VIEW_FIELDS = {
    "tilt_rad": tuple(np.asarray(ViewGeometry().tilt_rad, np.float64).tolist()),
    "camera_height_m": ViewGeometry().camera_height_m,
}


def config_from_dict(raw: dict[str, Any]) -> StaticConfig:
    """The StaticConfig of :func:`config_to_dict`'s output (lists back to tuples); unknown
    fields raise ConfigError naming them."""
    for name, default in _FORMER_VIEW_FIELDS.items():
        if name in raw and not np.allclose(raw[name], default, rtol=0, atol=1e-6):
            raise ConfigError(
                f"StaticConfig.{name} = {raw[name]!r}: the view geometry is Params.view.{name} "
                "now; move the value there"
            )
    return _from_dict(StaticConfig, raw, ignore=_FORMER_EXEC_FIELDS + tuple(_FORMER_VIEW_FIELDS))


def options_to_dict(options: ExecOptions) -> dict[str, Any]:
    """Plain dict of ExecOptions (for JSON records)."""
    return _to_dict(options)


def options_from_dict(raw: dict[str, Any]) -> ExecOptions:
    """The ExecOptions of :func:`options_to_dict`'s output; unknown fields raise ConfigError."""
    return _from_dict(ExecOptions, raw)
