"""The camera frame shared by the simulator and the real-robot adapter, and its pinhole model.

A :class:`Frame` is what every source (the renderer, a stereo or RGB-D camera, a recorded
session) hands to the recognizer and the attention pipeline.  Camera frame: x right, y up,
z forward (depth); pixel (row v, column u) looks along
((u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, 1).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Frame:
    """One camera frame.

    Attributes:
        rgb: f32[H, W, 3] colour in [0, 1].
        depth: f32[H, W] z-depth along the optical axis (m); NaN where unknown.
        intrinsics: f32[4] pinhole (fx, fy, cx, cy) in pixels.
        cam_pos: f32[3] optical centre (m, world frame).
        cam_axes: f32[3, 3] rows right, up, forward of the camera frame (world frame).
    """

    rgb: jax.Array
    depth: jax.Array
    intrinsics: jax.Array
    cam_pos: jax.Array
    cam_axes: jax.Array

    @staticmethod
    def from_arrays(
        rgb,
        depth,
        intrinsics,
        cam_pos,
        cam_axes,
        depth_scale_m: float = 1.0,
    ) -> Frame:
        """A validated Frame from plain (NumPy) arrays, e.g. a camera's.

        ``rgb`` uint8 [H, W, 3] (0..255) or float in [0, 1]; ``depth`` [H, W] in units of
        ``depth_scale_m`` metres (e.g. 0.001 for 16-bit millimetre images), zero, negative and
        non-finite values meaning unknown (stored as NaN); ``intrinsics`` (fx, fy, cx, cy) px;
        ``cam_pos`` [3] m; ``cam_axes`` [3, 3] orthonormal rows right, up, forward.
        Raises ValueError naming the field for a wrong shape, type or value.
        """
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or min(rgb.shape[:2]) < 2:
            raise ValueError(f"Frame.rgb has shape {rgb.shape}; expected (H, W, 3)")
        if rgb.dtype == np.uint8:
            rgb = rgb.astype(np.float32) / 255.0
        elif np.issubdtype(rgb.dtype, np.floating):
            if not np.all(np.isfinite(rgb)) or rgb.min() < 0.0 or rgb.max() > 1.0:
                raise ValueError(
                    f"Frame.rgb values span [{np.nanmin(rgb)}, {np.nanmax(rgb)}]; float colour "
                    "must be finite in [0, 1] (or pass uint8)"
                )
        else:
            raise ValueError(f"Frame.rgb dtype {rgb.dtype}; allowed uint8 or float")
        depth = np.asarray(depth)
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"Frame.depth has shape {depth.shape}; expected {rgb.shape[:2]}")
        if not (np.issubdtype(depth.dtype, np.number) and np.isfinite(depth_scale_m)):
            raise ValueError(f"Frame.depth dtype {depth.dtype} must be numeric")
        if not depth_scale_m > 0:
            raise ValueError(f"depth_scale_m = {depth_scale_m!r}; allowed (0, inf)")
        depth_m = depth.astype(np.float64) * depth_scale_m
        depth_m = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, np.nan)
        intr = np.asarray(intrinsics, np.float64).reshape(-1)
        h, w = rgb.shape[:2]
        if intr.shape != (4,) or not np.all(np.isfinite(intr)) or intr[0] <= 0 or intr[1] <= 0:
            raise ValueError(
                f"Frame.intrinsics = {np.asarray(intrinsics).tolist()}; expected (fx, fy, cx, cy) "
                "with fx, fy > 0"
            )
        if not (0 <= intr[2] <= w and 0 <= intr[3] <= h):
            raise ValueError(
                f"Frame.intrinsics principal point ({intr[2]}, {intr[3]}) lies outside the "
                f"{w} x {h} image"
            )
        pos = np.asarray(cam_pos, np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"Frame.cam_pos = {pos.tolist()}; expected 3 finite numbers (m)")
        axes = np.asarray(cam_axes, np.float64)
        if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-4):
            raise ValueError("Frame.cam_axes must be a 3 x 3 matrix with orthonormal rows")
        return Frame(
            rgb=jnp.asarray(rgb, jnp.float32),
            depth=jnp.asarray(depth_m, jnp.float32),
            intrinsics=jnp.asarray(intr, jnp.float32),
            cam_pos=jnp.asarray(pos, jnp.float32),
            cam_axes=jnp.asarray(axes, jnp.float32),
        )


jax.tree_util.register_dataclass(
    Frame, data_fields=["rgb", "depth", "intrinsics", "cam_pos", "cam_axes"], meta_fields=[]
)


def intrinsics_for(width: int, height: int, fov_h: float) -> np.ndarray:
    """Square-pixel pinhole intrinsics (fx, fy, cx, cy) for a horizontal field of view (rad)."""
    f = (width / 2) / np.tan(fov_h / 2)
    return np.array([f, f, width / 2, height / 2], np.float32)


def pixel_rays(width: int, height: int, intr: np.ndarray) -> np.ndarray:
    """Camera-frame directions f32[H, W, 3] (x right, y up, z forward = 1) through pixel centres."""
    fx, fy, cx, cy = intr
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    return np.stack([(u - cx) / fx, -(v - cy) / fy, np.ones_like(u)], axis=-1).astype(np.float32)


def frame_points(frame: Frame) -> jax.Array:
    """World point f32[H, W, 3] (m) seen by each pixel (NaN where the depth is unknown):
    cam_pos + depth * (ray_x right + ray_y up + forward).  Traceable."""
    fx, fy, cx, cy = (frame.intrinsics[i] for i in range(4))
    h, w = frame.depth.shape
    u = jnp.arange(w, dtype=jnp.float32) + 0.5
    v = jnp.arange(h, dtype=jnp.float32) + 0.5
    x = jnp.broadcast_to(((u - cx) / fx)[None, :], (h, w))
    y = jnp.broadcast_to((-(v - cy) / fy)[:, None], (h, w))
    cam = jnp.stack([x, y, jnp.ones_like(x)], axis=-1) * frame.depth[..., None]
    return frame.cam_pos + jnp.matmul(cam, frame.cam_axes, precision=jax.lax.Precision.HIGHEST)
