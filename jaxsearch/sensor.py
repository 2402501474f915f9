"""The detection function b(c, f), the recognizer's facing rule and the cost model t(f).

Detection profile (documented choice; the paper leaves b open).  Inside the influence range
Psi_f (frustum, recognizer range [d_min, d_max], line of sight):

    b = b_max * g(d; d_plateau, sigma_d) * g(-d; -near_plateau, sigma_near)
          * g(alpha; alpha_plateau, sigma_alpha) * g(-e; -edge_plateau, sigma_edge)
          * g(el'; elevation_plateau, sigma_elevation) * exp(-hidden_rate * h)

with d the camera-to-voxel distance, alpha the angle off the optical axis, e the voxel's
clearance inside the frame's nearest edge (:func:`jaxsearch.geometry.edge_clearance`: a target
near the edge is cut off), el its elevation seen from the optical centre (el' = el looking up,
elevation_down_scale * |el| looking down), h the hidden share of a target there (1 - the share
of its probe points seen, ``World.probes_seen``; 0 where the world has no probes) and the C1
"plateau Gaussian" g(x; x0, s) = 1 for x <= x0, exp(-(x - x0)^2 / (2 s^2)) for x > x0.  Outside
Psi_f, b = 0.  Inside Psi_f, b is clamped to at least ``B_FLOOR`` so that Psi_f = {b > 0}
exactly.  The near, edge, elevation and hidden terms are 1 at
:class:`~jaxsearch.params.DetectionProfile`'s defaults.

The soft variant replaces every hard edge by a sigmoid of the signed margin times ``sharpness``
and the occlusion test by the transmittance of :func:`jaxsearch.geometry.transmittance`; it tends
to the hard variant as ``sharpness`` grows (tested).

The relaxed variant (:func:`detection_probability_relaxed`, for gradients with respect to the
view geometry) relaxes only the frustum's and the recognizer range's edges, as the relaxed
searches relax their decisions: "soft" multiplies b by the sigmoids, "straight_through" keeps
the hard b in the forward pass (bit for bit) and takes the sigmoids' gradient.  With hard edges
a tilt or a camera height moves voxels across the frame's edges without any derivative, so
their gradient would hold only the off-axis and distance terms'.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import geometry
from jaxsearch.config import DetectionProfile, Params

B_FLOOR = 1e-30


def plateau_gaussian(x: jax.Array, x0: jax.Array, sigma: jax.Array) -> jax.Array:
    """g(x; x0, sigma): 1 for x <= x0, exp(-(x - x0)^2 / (2 sigma^2)) beyond. Any shape."""
    excess = jnp.maximum(x - x0, 0.0)
    return jnp.exp(-0.5 * (excess / sigma) ** 2)


def falloff(
    cam_coords: jax.Array,
    profile: DetectionProfile,
    fov_h: float,
    fov_v: float,
    rise_m: jax.Array,
    seen_fraction: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Unclipped profile b_max * g_d * g_near * g_alpha * g_edge * g_elevation * g_hidden and
    the distance d (m) for camera-frame points f32[N, 3] that lie ``rise_m`` (f32[N], m) above
    the optical centre, a share ``seen_fraction`` (f32[N]; None: all) of whose probe points is
    seen."""
    d = geometry.safe_sqrt(jnp.sum(cam_coords * cam_coords, axis=-1))
    alpha = geometry.off_axis_angle(cam_coords)
    edge = geometry.edge_clearance(cam_coords, fov_h, fov_v)
    elevation = geometry.safe_arcsin(jnp.clip(rise_m / jnp.maximum(d, 1e-9), -1.0, 1.0))
    steepness = jnp.where(elevation >= 0.0, elevation, -profile.elevation_down_scale * elevation)
    g = (
        plateau_gaussian(d, profile.d_plateau_m, profile.sigma_d_m)
        * plateau_gaussian(-d, -profile.near_plateau_m, profile.sigma_near_m)
        * plateau_gaussian(alpha, profile.alpha_plateau_rad, profile.sigma_alpha_rad)
        * plateau_gaussian(-edge, -profile.edge_plateau_m, profile.sigma_edge_m)
        * plateau_gaussian(steepness, profile.elevation_plateau_rad, profile.sigma_elevation_rad)
    )
    if seen_fraction is not None:
        g = g * jnp.exp(-profile.hidden_rate * (1.0 - seen_fraction))
    return profile.b_max * g, d


def detection_probability(
    cam_coords: jax.Array,
    visible: jax.Array,
    profile: DetectionProfile,
    fov_h: float,
    fov_v: float,
    rise_m: jax.Array,
    seen_fraction: jax.Array | None = None,
) -> jax.Array:
    """Hard detection function b(c, f), f32[N].

    Args:
        cam_coords: f32[N, 3] voxel centres in the camera frame of action f (m).
        visible: bool[N] line of sight from the optical centre to each voxel.
        profile: detection profile (model or truth).
        fov_h, fov_v: full fields of view (rad).
        rise_m: f32[N] height of each voxel centre above the optical centre (m), for the
            elevation term.
        seen_fraction: f32[N] share of each voxel's probe points seen (the hidden term), or
            None (every target whose centre is seen is wholly seen).
    """
    b, d = falloff(cam_coords, profile, fov_h, fov_v, rise_m, seen_fraction)
    inside = hard_edges(cam_coords, d, profile, fov_h, fov_v) & visible
    return jnp.where(inside, jnp.maximum(b, B_FLOOR), 0.0)


def hard_edges(
    cam_coords: jax.Array, d: jax.Array, profile: DetectionProfile, fov_h: float, fov_v: float
) -> jax.Array:
    """bool[N]: inside the frustum and the recognizer's range [d_min_m, d_max_m] (d: f32[N]
    the distances, m); occlusion aside."""
    return (
        geometry.in_frustum(cam_coords, fov_h, fov_v)
        & (d >= profile.d_min_m)
        & (d <= profile.d_max_m)
    )


def soft_edges(
    cam_coords: jax.Array,
    d: jax.Array,
    profile: DetectionProfile,
    fov_h: float,
    fov_v: float,
    sharpness: float | jax.Array,
) -> jax.Array:
    """f32[N]: :func:`hard_edges` as the product of the sigmoids of ``sharpness`` times the
    signed margins (the distance-normalized frustum margins and the range margins in m)."""
    m_h, m_v, _ = geometry.frustum_margins(cam_coords, fov_h, fov_v)
    s = jax.nn.sigmoid
    return (
        s(sharpness * m_h)
        * s(sharpness * m_v)
        * s(sharpness * (d - profile.d_min_m))
        * s(sharpness * (profile.d_max_m - d))
    )


def detection_probability_soft(
    cam_coords: jax.Array,
    transmittance: jax.Array,
    profile: DetectionProfile,
    fov_h: float,
    fov_v: float,
    sharpness: float | jax.Array,
    rise_m: jax.Array,
    seen_fraction: jax.Array | None = None,
) -> jax.Array:
    """Smooth detection function, f32[N]: sigmoid frustum and range edges times transmittance.

    ``sharpness`` (1/m, applied to distance-normalized frustum margins and to range margins in m)
    sets how steep the edges are; large values recover :func:`detection_probability`.
    ``rise_m`` and ``seen_fraction`` as there.
    """
    b, d = falloff(cam_coords, profile, fov_h, fov_v, rise_m, seen_fraction)
    return b * soft_edges(cam_coords, d, profile, fov_h, fov_v, sharpness) * transmittance


EDGE_MODES = ("soft", "straight_through")
"""How :func:`detection_probability_relaxed` relaxes the edges."""


def detection_probability_relaxed(
    cam_coords: jax.Array,
    visible: jax.Array,
    profile: DetectionProfile,
    fov_h: float,
    fov_v: float,
    rise_m: jax.Array,
    seen_fraction: jax.Array | None,
    mode: str,
    sharpness: float,
) -> tuple[jax.Array, jax.Array]:
    """(b f32[N], inside f32[N]): :func:`detection_probability` (same arguments) with its
    frustum and range edges relaxed as ``mode`` (:data:`EDGE_MODES`) by the sigmoids of
    ``sharpness`` times the signed margins (the distance-normalized frustum margins of
    :func:`jaxsearch.geometry.frustum_margins` and the range margins in m, as
    :func:`detection_probability_soft`), and ``inside`` the relaxed indicator of the influence
    range (line of sight stays hard).  "straight_through": the forward values are the hard
    ones exactly (b, and inside 0 or 1)."""
    b, d = falloff(cam_coords, profile, fov_h, fov_v, rise_m, seen_fraction)
    hard = hard_edges(cam_coords, d, profile, fov_h, fov_v).astype(jnp.float32)
    soft = soft_edges(cam_coords, d, profile, fov_h, fov_v, sharpness)
    edges = soft if mode == "soft" else hard + (soft - jax.lax.stop_gradient(soft))
    inside = edges * visible.astype(jnp.float32)
    return jnp.maximum(b, B_FLOOR) * inside, inside


def faces_camera(
    target_pos: jax.Array, target_yaw: jax.Array, cam_pos: jax.Array, limit: jax.Array
) -> jax.Array:
    """The recognizer's view dependence: True when the target's front faces the camera.

    The front normal is (cos yaw, sin yaw, 0); the test compares it with the horizontal direction
    from the target to the camera and passes when the angle between them is <= ``limit`` (rad).
    """
    dx = cam_pos[..., 0] - target_pos[..., 0]
    dy = cam_pos[..., 1] - target_pos[..., 1]
    bearing = jnp.arctan2(dy, dx)
    delta = bearing - target_yaw
    diff = jnp.arctan2(jnp.sin(delta), jnp.cos(delta))
    return jnp.abs(diff) <= limit


def slew_time(
    pan_from: jax.Array, tilt_from: jax.Array, pan_to: jax.Array, tilt_to: jax.Array, params: Params
) -> jax.Array:
    """Pan-tilt slew time (s): both axes move together, so the slower axis sets the time."""
    return jnp.maximum(
        jnp.abs(pan_to - pan_from) * params.pan_time_s_per_rad,
        jnp.abs(tilt_to - tilt_from) * params.tilt_time_s_per_rad,
    )


def look_cost(
    pan_from: jax.Array,
    tilt_from: jax.Array,
    pan_to: jax.Array,
    tilt_to: jax.Array,
    params: Params,
    attention: bool | jax.Array = False,
) -> jax.Array:
    """t(f) of a look (s): slew + capture/recognition (+ saliency processing with attention)."""
    extra = jnp.where(attention, params.saliency_time_s, 0.0)
    return slew_time(pan_from, tilt_from, pan_to, tilt_to, params) + params.look_time_s + extra


def travel_time(distance_m: jax.Array, params: Params) -> jax.Array:
    """Time (s) to drive ``distance_m`` along the floor at the robot's speed."""
    return distance_m / params.speed_m_per_s
