"""Voxel coordinates, camera poses, the pinhole frustum and occlusion by ray marching.

Conventions (SI units throughout):

* World frame: x, y horizontal, z up; the floor is z = 0.
* Voxel (i, j, k) of a grid with corner ``origin`` (f32[3], m) and edge ``voxel_size`` (m) has its
  centre at ``origin + (index + 0.5) * voxel_size``.
* The camera's optical centre sits on the pan-tilt axes at ``camera_height`` above the robot's
  base point; azimuth = robot yaw + pan, elevation = tilt (positive up).
* Camera frame: ``z_c`` along the optical axis (depth), ``x_c`` to the right, ``y_c`` up.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def point_to_voxel(points: jax.Array, origin: jax.Array, voxel_size: float) -> jax.Array:
    """Integer voxel index of each point, i32[..., 3] (may lie outside the grid)."""
    return jnp.floor((points - origin) / voxel_size).astype(jnp.int32)


def voxel_centres(shape: tuple[int, int, int], origin: jax.Array, voxel_size: float) -> jax.Array:
    """f32[X * Y * Z, 3]: the centres (m) of a grid's voxels in C order (voxel (0, 0, 0) with its
    outer corner at ``origin``, edge ``voxel_size`` m)."""
    idx = jnp.stack(jnp.meshgrid(*[jnp.arange(n) for n in shape], indexing="ij"), axis=-1)
    return jnp.asarray(origin, jnp.float32) + (idx.reshape(-1, 3) + 0.5) * voxel_size


PROBE_INSET = 2.0 / 3.0
"""Where a target's probe points sit: at this fraction of its half edge from its centre along
each axis (inside the cube, so that a probe of a target standing on a surface is not hidden by
that surface's own voxels)."""


def cube_probe_points(centres: jax.Array, half_m: float) -> jax.Array:
    """f32[N, 8, 3]: the eight probe points (m) of an axis-aligned cube of half edge ``half_m``
    centred on each of ``centres`` f32[N, 3], at (+-1, +-1, +-1) * PROBE_INSET * half_m from the
    centre (the model does not know the target's yaw, so the probes ignore it).  The share of
    them with a line of sight estimates how much of a target there is seen."""
    signs = jnp.asarray([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], jnp.float32)
    return jnp.asarray(centres, jnp.float32)[:, None, :] + signs * (PROBE_INSET * half_m)


def camera_position(base_xy: jax.Array, camera_height: float) -> jax.Array:
    """Optical centre f32[..., 3] of a camera at ``camera_height`` above base points f32[..., 2]."""
    h = jnp.full(base_xy.shape[:-1] + (1,), camera_height, dtype=jnp.float32)
    return jnp.concatenate([base_xy.astype(jnp.float32), h], axis=-1)


def camera_axes(yaw: jax.Array, pan: jax.Array, tilt: jax.Array) -> jax.Array:
    """Rows (right, up, forward) of the camera frame in world coordinates, f32[..., 3, 3].

    Args:
        yaw: robot heading (rad), pan: pan angle relative to the heading (rad),
        tilt: elevation of the optical axis (rad, positive up). Broadcastable shapes.
    """
    az = yaw + pan
    ca, sa = jnp.cos(az), jnp.sin(az)
    ct, st = jnp.cos(tilt), jnp.sin(tilt)
    zero = jnp.zeros_like(ca * ct)
    right = jnp.stack([sa + zero, -ca + zero, zero], axis=-1)
    up = jnp.stack([-st * ca, -st * sa, ct + zero], axis=-1)
    forward = jnp.stack([ct * ca, ct * sa, st + zero], axis=-1)
    return jnp.stack([right, up, forward], axis=-2)


def camera_coordinates(points: jax.Array, cam_pos: jax.Array, axes: jax.Array) -> jax.Array:
    """Points f32[N, 3] expressed in the camera frame (x_c right, y_c up, z_c depth), f32[N, 3].

    Full float32 precision (no TF32 on GPUs): frustum edges and b must not depend on the device.
    """
    return jnp.matmul(points - cam_pos, axes.T, precision=jax.lax.Precision.HIGHEST)


@jax.custom_jvp
def safe_sqrt(x: jax.Array) -> jax.Array:
    """sqrt(x) of x >= 0, any shape, whose derivative is 0 instead of infinite where x = 0
    (the view geometry's gradients meet points on a camera's axis).  The values are
    ``jnp.sqrt``'s, from the same program: a select around the square root made XLA's CPU
    code give other last bits for another batch size."""
    return jnp.sqrt(x)


@safe_sqrt.defjvp
def _safe_sqrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = jnp.sqrt(x)
    positive = x > 0.0
    return y, jnp.where(positive, 0.5 * dx / jnp.where(positive, y, 1.0), 0.0)


@jax.custom_jvp
def safe_arcsin(x: jax.Array) -> jax.Array:
    """arcsin(x) of x in [-1, 1], any shape, whose derivative is 0 instead of infinite at +-1
    (``jnp.arcsin``'s values, from the same program)."""
    return jnp.arcsin(x)


@safe_arcsin.defjvp
def _safe_arcsin_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    inner = jnp.abs(x) < 1.0
    slope = 1.0 / jnp.sqrt(jnp.where(inner, 1.0 - x * x, 1.0))
    return jnp.arcsin(x), jnp.where(inner, slope * dx, 0.0)


def frustum_margins(cam_coords: jax.Array, fov_h: float, fov_v: float) -> tuple[jax.Array, ...]:
    """Signed margins of the pinhole frustum test, normalized by distance.

    A point is inside the frustum exactly when both margins are >= 0:
    ``m_h = (tan(fov_h / 2) z_c - |x_c|) / d`` and ``m_v = (tan(fov_v / 2) z_c - |y_c|) / d``
    (these are negative for points behind the camera).  Returns (m_h, m_v, d), each f32[N].
    """
    x, y, z = cam_coords[..., 0], cam_coords[..., 1], cam_coords[..., 2]
    d = safe_sqrt(x * x + y * y + z * z)
    safe_d = jnp.maximum(d, 1e-9)
    m_h = (jnp.tan(0.5 * fov_h) * z - jnp.abs(x)) / safe_d
    m_v = (jnp.tan(0.5 * fov_v) * z - jnp.abs(y)) / safe_d
    return m_h, m_v, d


def edge_clearance(cam_coords: jax.Array, fov_h: float, fov_v: float) -> jax.Array:
    """Distance (m) from each camera-frame point f32[N, 3] to the nearest side plane of the
    frustum, f32[N]: ``min(z sin(fov_h / 2) - |x| cos(fov_h / 2), z sin(fov_v / 2) - |y|
    cos(fov_v / 2))``, >= 0 exactly inside (a target centred there is cut off by the frame's
    edge when this is below its half size)."""
    x, y, z = cam_coords[..., 0], cam_coords[..., 1], cam_coords[..., 2]
    e_h = z * math.sin(0.5 * fov_h) - jnp.abs(x) * math.cos(0.5 * fov_h)
    e_v = z * math.sin(0.5 * fov_v) - jnp.abs(y) * math.cos(0.5 * fov_v)
    return jnp.minimum(e_h, e_v)


FRUSTUM_SLACK = 1e-6
"""How far outside a side plane of the frustum a point still counts as inside it (a margin of
:func:`frustum_margins`, a share of the distance).  A side plane through a camera standing on a
voxel centre, along a grid axis (the pan plus or minus half the field of view a multiple of
90 degrees), holds a whole plane of voxel centres exactly; with the slack they are inside in
float32 and float64 alike, as in exact arithmetic, so the NumPy oracle agrees."""


def in_frustum(cam_coords: jax.Array, fov_h: float, fov_v: float) -> jax.Array:
    """Pinhole frustum test, bool[N]: in front of the camera and inside both half-angles (to
    within :data:`FRUSTUM_SLACK`)."""
    m_h, m_v, _ = frustum_margins(cam_coords, fov_h, fov_v)
    inside = (m_h >= -FRUSTUM_SLACK) & (m_v >= -FRUSTUM_SLACK)
    return inside & (cam_coords[..., 2] > 0.0)


@jax.custom_jvp
def off_axis_angle(cam_coords: jax.Array) -> jax.Array:
    """Angle (rad) between the optical axis and the ray to each point, f32[N] (its derivative
    0 at the camera's own point, where arctan2's is NaN)."""
    x, y, z = cam_coords[..., 0], cam_coords[..., 1], cam_coords[..., 2]
    return jnp.arctan2(jnp.sqrt(x * x + y * y), z)


@off_axis_angle.defjvp
def _off_axis_angle_jvp(primals, tangents):
    def guarded(c):
        x, y, z = c[..., 0], c[..., 1], c[..., 2]
        h = safe_sqrt(x * x + y * y)
        away = (h > 0.0) | (z != 0.0)
        return jnp.where(away, jnp.arctan2(jnp.where(away, h, 1.0), z), 0.0)

    return off_axis_angle(primals[0]), jax.jvp(guarded, primals, tangents)[1]


def _ray_samples(cam_pos: jax.Array, targets: jax.Array, num_samples: int) -> jax.Array:
    """Sample points f32[N, K, 3] at fractions k / (K + 1), k = 1..K, of each camera->target ray."""
    frac = jnp.arange(1, num_samples + 1, dtype=jnp.float32) / (num_samples + 1)
    return cam_pos + frac[None, :, None] * (targets - cam_pos)[:, None, :]


def line_of_sight(
    occupancy: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    cam_pos: jax.Array,
    targets: jax.Array,
    num_samples: int,
) -> jax.Array:
    """Hard occlusion test by ray marching, bool[N].

    The segment from ``cam_pos`` (f32[3]) to each target point (f32[N, 3]) is sampled at
    ``num_samples`` evenly spaced interior points; the target is visible when no sample falls in
    an occupied voxel of ``occupancy`` (bool[X, Y, Z]).  Samples outside the grid count as free.
    Choose ``num_samples`` so that the spacing stays below half a voxel (StaticConfig.ray_samples).
    """
    pts = _ray_samples(cam_pos, targets, num_samples)
    idx = point_to_voxel(pts, origin, voxel_size)
    shape = jnp.asarray(occupancy.shape)
    inside = jnp.all((idx >= 0) & (idx < shape), axis=-1)
    idx = jnp.clip(idx, 0, shape - 1)
    blocked = occupancy[idx[..., 0], idx[..., 1], idx[..., 2]] & inside
    return ~jnp.any(blocked, axis=-1)


def transmittance(
    occupancy: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    cam_pos: jax.Array,
    targets: jax.Array,
    num_samples: int,
    sharpness: float | jax.Array,
) -> jax.Array:
    """Soft, differentiable line of sight in [0, 1], f32[N].

    Each ray sample reads a soft occupancy o = sum over the 8 nearest voxel centres n of
    ``occ_n * prod_axes sigmoid(sharpness * (1/2 - |p_a - c_na| / voxel_size))`` (a sigmoid-edged
    box around each voxel), and T = prod_k (1 - min(o_k, 1)).  As ``sharpness`` grows the box
    weights tend to the indicator of the voxel containing the sample, so T tends to the hard
    :func:`line_of_sight`.  Gradients flow to ``cam_pos`` and ``targets``.
    """
    occ = occupancy.astype(jnp.float32)
    pts = _ray_samples(cam_pos, targets, num_samples)
    rel = (pts - origin) / voxel_size - 0.5  # voxel-centre coordinates
    base = jnp.floor(rel).astype(jnp.int32)
    shape = jnp.asarray(occupancy.shape)
    total = jnp.zeros(pts.shape[:-1], jnp.float32)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                n = base + jnp.asarray([dx, dy, dz], jnp.int32)
                valid = jnp.all((n >= 0) & (n < shape), axis=-1)
                nc = jnp.clip(n, 0, shape - 1)
                o = occ[nc[..., 0], nc[..., 1], nc[..., 2]] * valid
                dist = jnp.abs(rel - n.astype(jnp.float32))
                w = jnp.prod(jax.nn.sigmoid(sharpness * (0.5 - dist)), axis=-1)
                total = total + o * w
    return jnp.prod(1.0 - jnp.clip(total, 0.0, 1.0), axis=-1)
