"""The model's values: a pytree of scalars (thresholds, detection profiles, costs, the prior).

:class:`Params` is traced, so it can be changed without recompiling, vmapped over for sweeps, or
differentiated.  Everything inside is SI: metres, radians, seconds.  Defaults come from
DESIGN.md section 3 (the paper and the authors' released code).  Each class validates itself on
construction and raises :class:`~jaxsearch.errors.ConfigError` naming the field, the value and
the allowed range; traced values (inside jit/vmap) are not checked.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.errors import ConfigError, check_range, is_concrete

__all__ = [
    "CAMERA_HEIGHT_M",
    "AttentionParams",
    "DetectionProfile",
    "Params",
    "ViewGeometry",
    "canonical_params",
    "field_names",
    "num_views",
    "view_angles",
    "field_value",
    "params_from_dict",
    "params_to_dict",
    "pytree_dataclass",
    "with_fields",
]


def pytree_dataclass(cls):
    """Frozen dataclass registered as a JAX pytree whose fields are all data (traced) leaves."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


@pytree_dataclass
class DetectionProfile:
    """Detection function b(c, f) inside the influence range, as documented in ``sensor.py``.

    b = b_max * g(d; d_plateau_m, sigma_d_m) * g(-d; -near_plateau_m, sigma_near_m)
          * g(alpha; alpha_plateau_rad, sigma_alpha_rad)
          * g(-e; -edge_plateau_m, sigma_edge_m)
          * g(el'; elevation_plateau_rad, sigma_elevation_rad)
          * exp(-hidden_rate * h)
    for voxels inside the frustum, inside [d_min_m, d_max_m] and not occluded; 0 elsewhere.
    g(x; x0, s) = 1 for x <= x0 and exp(-(x - x0)^2 / (2 s^2)) beyond (C1-smooth at x0).

    d is the camera-to-voxel distance (m); alpha the angle off the optical axis (rad); e the
    edge clearance (m), how far the voxel lies inside the frame's nearest side plane (a target
    there is cut off by the frame's edge when e is below its half size); el the elevation
    (rad) of the voxel seen from the optical centre, el' = el looking up and
    ``elevation_down_scale`` * |el| looking down; h the hidden share of the target, the share of
    its eight probe points (:func:`jaxsearch.geometry.cube_probe_points`) without a line of
    sight (:attr:`jaxsearch.world.World.probes_seen`; 0 in a world without probes).  The
    defaults of the near, edge, elevation and hidden terms (near_plateau_m 0, edge_plateau_m 0,
    elevation_plateau_rad pi/2 with elevation_down_scale 1, hidden_rate 0) make them 1
    everywhere: b of distance and off-axis angle alone.  The rendered profile
    (``jaxsearch.calibration``) fits all of them.
    """

    b_max: Any = 0.95
    d_min_m: Any = 0.5
    d_max_m: Any = 3.0
    d_plateau_m: Any = 1.5
    sigma_d_m: Any = 1.5
    alpha_plateau_rad: Any = math.radians(10.0)
    sigma_alpha_rad: Any = math.radians(25.0)
    edge_plateau_m: Any = 0.0
    sigma_edge_m: Any = 0.05
    elevation_plateau_rad: Any = math.pi / 2
    sigma_elevation_rad: Any = math.radians(20.0)
    near_plateau_m: Any = 0.0
    sigma_near_m: Any = 0.1
    elevation_down_scale: Any = 1.0
    hidden_rate: Any = 0.0

    def __post_init__(self) -> None:
        o = "DetectionProfile"
        check_range(o, "b_max", self.b_max, 0.0, 1.0, lo_open=True)
        check_range(o, "d_min_m", self.d_min_m, 0.0, 100.0)
        check_range(o, "d_max_m", self.d_max_m, 0.0, 100.0, lo_open=True)
        check_range(o, "d_plateau_m", self.d_plateau_m, 0.0, 100.0)
        check_range(o, "sigma_d_m", self.sigma_d_m, 0.0, 100.0, lo_open=True)
        check_range(o, "alpha_plateau_rad", self.alpha_plateau_rad, 0.0, math.pi)
        check_range(o, "sigma_alpha_rad", self.sigma_alpha_rad, 0.0, math.pi, lo_open=True)
        check_range(o, "edge_plateau_m", self.edge_plateau_m, 0.0, 10.0)
        check_range(o, "sigma_edge_m", self.sigma_edge_m, 0.0, 10.0, lo_open=True)
        check_range(o, "elevation_plateau_rad", self.elevation_plateau_rad, 0.0, math.pi)
        check_range(o, "sigma_elevation_rad", self.sigma_elevation_rad, 0.0, math.pi, lo_open=True)
        check_range(o, "near_plateau_m", self.near_plateau_m, 0.0, 100.0)
        check_range(o, "sigma_near_m", self.sigma_near_m, 0.0, 100.0, lo_open=True)
        check_range(o, "elevation_down_scale", self.elevation_down_scale, 0.0, 100.0, lo_open=True)
        check_range(o, "hidden_rate", self.hidden_rate, 0.0, 100.0)
        if is_concrete(self.d_min_m) and is_concrete(self.d_max_m):
            if float(np.max(np.asarray(self.d_min_m))) >= float(np.min(np.asarray(self.d_max_m))):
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
        kappa: the saliency update's strength: a voxel of saliency 1 is believed (1 + kappa)
            times as likely to hold the target as before, once over a search under
            ``StaticConfig.saliency_rule`` "max" (:func:`jaxsearch.belief.saliency_update_bounded`),
            on every frame under "product". Range [0, 1e4].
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
        check_range(o, "mask_quantile", self.mask_quantile, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range(o, "aim_weight", self.aim_weight, 0.0, 1.0)
        check_range(o, "hb_weight", self.hb_weight, 0.0, 1.0)
        check_range(o, "kappa", self.kappa, 0.0, 1e4)
        check_range(o, "mask_sharpness", self.mask_sharpness, 0.0, 1e6)


CAMERA_HEIGHT_M = 0.72
"""The released code's camera height (m): :class:`ViewGeometry`'s default, and the height a
world's lines of sight are built for unless told otherwise."""


@pytree_dataclass
class ViewGeometry:
    """The camera's continuous geometry: traced, so it can be swept, vmapped or differentiated.

    Attributes:
        tilt_rad: f32[T] the view grid's tilt angles (rad, positive up), each in
            [-pi/2, pi/2]; the grid is ``StaticConfig.pan_rad`` x these, V = len(pan) x T
            views, view v = i_pan * T + i_tilt (:func:`jaxsearch.config.view_angles`).  T
            sets array shapes, the values do not.  Released code: -20, 0, 20 degrees.
        camera_height_m: height (m) of the pan-tilt centre, which is also the optical centre,
            above the floor; (0, 10].  Released code: 0.72 m.  A world's lines of sight
            (``World.visible``, ``World.probes_seen``) are marched from one height, the one it
            was built for (``camera_height_m`` of :func:`jaxsearch.scene_world.load_world`);
            a run checks that a concrete height equals it.  Traced (differentiated), the
            height moves the camera for b's distances, angles and elevations while the lines of
            sight stay the world's: occlusion is piecewise constant in the height, so this is
            the derivative almost everywhere, and a tuned height is judged in a world built
            for it.
    """

    tilt_rad: Any = tuple(math.radians(t) for t in (-20.0, 0.0, 20.0))
    camera_height_m: Any = CAMERA_HEIGHT_M

    def __post_init__(self) -> None:
        o = "ViewGeometry"
        if isinstance(self.tilt_rad, (tuple, list, np.ndarray)):
            tilts = np.asarray(self.tilt_rad, np.float32)
            if tilts.ndim != 1 or tilts.size < 1:
                raise ConfigError(
                    f"{o}.tilt_rad has shape {tilts.shape}; it needs one or more angles (f32[T])"
                )
            object.__setattr__(self, "tilt_rad", tilts)
        check_range(o, "tilt_rad", self.tilt_rad, -math.pi / 2, math.pi / 2)
        check_range(o, "camera_height_m", self.camera_height_m, 0.0, 10.0, lo_open=True)

    @property
    def num_tilts(self) -> int:
        """T, the number of tilt angles (static: the leaf's shape)."""
        return int(np.shape(self.tilt_rad)[0])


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
        viewing_radius_m: unknown boundaries (``StaticConfig.boundaries``): the radius (m) of
            the robot's viewing sphere around the camera, within which its search region
            grows (the paper: set by the stereo range and the recognizer's range; default the
            stereo range, 5 m). Range (0, 100].
        view: the camera's tilt angles and height (:class:`ViewGeometry`).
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
    viewing_radius_m: Any = 5.0
    view: ViewGeometry = dataclasses.field(default_factory=ViewGeometry)

    def __post_init__(self) -> None:
        o = "Params"
        check_range(o, "theta_move", self.theta_move, 0.0, 1.0)
        check_range(o, "p_out", self.p_out, 0.0, 1.0, hi_open=True)
        check_range(o, "facing_limit_rad", self.facing_limit_rad, 0.0, math.pi)
        check_range(o, "look_time_s", self.look_time_s, 0.0, 1e6, lo_open=True)
        check_range(o, "saliency_time_s", self.saliency_time_s, 0.0, 1e6)
        check_range(o, "pan_time_s_per_rad", self.pan_time_s_per_rad, 0.0, 1e6)
        check_range(o, "tilt_time_s_per_rad", self.tilt_time_s_per_rad, 0.0, 1e6)
        check_range(o, "speed_m_per_s", self.speed_m_per_s, 0.0, 100.0, lo_open=True)
        check_range(o, "viewing_radius_m", self.viewing_radius_m, 0.0, 100.0, lo_open=True)

    def replace(self, **changes: Any) -> Params:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _tilts(view: Params | ViewGeometry | jax.Array) -> Any:
    if isinstance(view, Params):
        return view.view.tilt_rad
    return view.tilt_rad if isinstance(view, ViewGeometry) else view


def num_views(config: Any, view: Params | ViewGeometry | jax.Array) -> int:
    """V = number of pan angles (``config.pan_rad``, a StaticConfig's) x number of tilt
    angles (of ``Params.view.tilt_rad``, a ViewGeometry's, or an f32[T] array; static, its
    shape)."""
    return len(config.pan_rad) * int(np.shape(_tilts(view))[0])


def view_angles(config: Any, view: Params | ViewGeometry | jax.Array) -> jax.Array:
    """f32[V, 2]: (pan, tilt) in rad of each view, view v = i_pan * T + i_tilt: the pans of
    ``config`` (a StaticConfig) by the tilts of ``Params.view.tilt_rad`` (a ViewGeometry's, or
    an f32[T] array; traced with them)."""
    tilts = jnp.asarray(_tilts(view), jnp.float32)
    pans = jnp.asarray(np.asarray(config.pan_rad, np.float32))
    grid = jnp.stack(jnp.meshgrid(pans, tilts, indexing="ij"), axis=-1)
    return grid.reshape(-1, 2)


def params_to_dict(params: Params) -> dict[str, Any]:
    """Plain nested dict of a concrete Params (for JSON records)."""

    def conv(x: Any) -> Any:
        if dataclasses.is_dataclass(x):
            return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
        arr = np.asarray(x)
        return arr.item() if arr.ndim == 0 else arr.tolist()

    return conv(params)


def params_from_dict(raw: dict[str, Any]) -> Params:
    """The Params of :func:`params_to_dict`'s output; unknown fields raise ConfigError."""
    nested = {
        "model": DetectionProfile,
        "truth": DetectionProfile,
        "attention": AttentionParams,
        "view": ViewGeometry,
    }

    def build(cls, values: dict[str, Any], where: str):
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(f"unknown {where} field(s) {unknown}")
        return cls(**values)

    parts = {k: build(nested[k], v, f"Params.{k}") if k in nested else v for k, v in raw.items()}
    return build(Params, parts, "Params")


def _get(params: Params, name: str) -> Any:
    value = params
    for part in name.split("."):
        value = getattr(value, part)
    return value


def canonical_params(params: Params) -> Params:
    """Params with every leaf a concrete f32 (bool for switches) array, so that new values of any
    Python or NumPy type reuse the same compilation."""

    def conv(x):
        if isinstance(x, (bool, np.bool_)) or np.dtype(getattr(x, "dtype", float)) == np.bool_:
            return jnp.asarray(x, bool)
        return jnp.asarray(x, jnp.float32)

    return jax.tree.map(conv, params)


_INDEXED = re.compile(r"^(?P<name>[\w.]+)\[(?P<index>\d+)\]$")


def _split_index(name: str) -> tuple[str, int | None]:
    """("view.tilt_rad", 1) of "view.tilt_rad[1]"; (name, None) of a name without an index."""
    m = _INDEXED.match(name)
    return (m["name"], int(m["index"])) if m else (name, None)


def field_names(params: Params) -> list[str]:
    """The dotted names of every field of ``params`` ("theta_move", "model.b_max", ...)."""
    names = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            names += [f"{f.name}.{sub}" for sub in field_names(value)]
        else:
            names.append(f.name)
    return names


def field_value(params: Params, name: str) -> float:
    """The value of the dotted field ``name`` of a concrete ``params`` ("model.b_max"; an
    element of a vector field by its index, "view.tilt_rad[1]")."""
    base, index = _split_index(name)
    value = params
    for part in base.split("."):
        value = getattr(value, part)
    arr = np.asarray(value)
    return float(arr if index is None else arr[index])


def with_fields(params: Params, values: dict[str, Any]) -> Params:
    """A copy of ``params`` with the dotted fields of ``values`` replaced ({"theta_move": x,
    "model.b_max": y}, an element of a vector field by its index: {"view.tilt_rad[1]": z});
    values may be traced (to differentiate with respect to some fields).  ConfigError for a
    name that is not a field (or an index out of its range), listing the names."""
    names = field_names(params)
    unknown = sorted(n for n in values if _split_index(n)[0] not in names)
    if unknown:
        raise ConfigError(f"Params field(s) {unknown} unknown; allowed {', '.join(names)}")
    elements: dict[str, dict[int, Any]] = {}
    for name in [n for n in values if _split_index(n)[1] is not None]:
        base, index = _split_index(name)
        size = int(np.size(_get(params, base)))
        if index >= size:
            raise ConfigError(f"Params.{name}: index out of range; allowed {base}[0..{size - 1}]")
        elements.setdefault(base, {})[index] = values[name]
    values = {n: v for n, v in values.items() if _split_index(n)[1] is None}
    for base, by_index in elements.items():
        vector = jnp.asarray(values.get(base, _get(params, base)), jnp.float32)
        for index, value in by_index.items():
            vector = vector.at[index].set(value)
        values[base] = vector
    nested: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    for name, value in values.items():
        head, _, rest = name.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[name] = value
    for head, sub in nested.items():
        top[head] = dataclasses.replace(getattr(params, head), **sub)
    return dataclasses.replace(params, **top)
