"""Batched RGB-D frames from the robot's camera by ray casting with ``mjx.ray``.

Each pixel casts one ray from the optical centre of camera ``eye`` (pose from MJX forward
kinematics, :class:`jaxsearch.scenes.robot.RobotKinematics`).  The robot's own bodies are excluded.
``mjx.ray`` gives the distance and geom id of the first hit.  Colour is computed from the hit
point in the hit geom's own frame:

* the geom's material colour times a procedural texture that depends on its kind (read off the geom
  name): floor tiles, wall plaster, wood grain on desks, tables and shelves, and a fine pattern on
  cabinets and chairs.  The target's front face (+x of its body) carries the recognizer's 4 x 4 code
  (:func:`jaxsearch.recognizer.face_code`), bright 1.0 and dark 0.12; its other faces are plain;
* Lambert shading with the analytic surface normal of the primitive: ambient 0.25, a fixed light
  0.45 and a camera headlight 0.3.

Depth is the z-depth along the optical axis in metres, NaN where no geom is hit.  The scene's
target is a mocap body (:func:`jaxsearch.scenes.mjcf.with_movable_target`), so frames are pure
functions of (x, y, yaw, pan, tilt, target position, target yaw): jit- and vmap-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.frame import Frame, intrinsics_for, pixel_rays
from jaxsearch.scenes.mjcf import Scene, with_movable_target
from jaxsearch.scenes.robot import RobotKinematics, mjx_module
from jaxsearch.target import face_code

KINDS = ("plain", "floor", "wall", "wood", "fine", "target")
_KIND_OF = {
    "floor": "floor",
    "wall": "wall",
    "desk": "wood",
    "table": "wood",
    "shelf": "wood",
    "cabinet": "fine",
    "chair": "fine",
    "target": "target",
}
HIGH = jax.lax.Precision.HIGHEST  # full float32 on GPUs (depth must be exact to 1e-4 m)
LIGHT = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])


def _kind(name: str) -> int:
    base = name.rstrip("0123456789_").split("_")[0]
    return KINDS.index(_KIND_OF.get(base, "plain"))


class Renderer:
    """Ray-cast RGB-D frames of a scene with the robot in it."""

    def __init__(
        self, scene: Scene, width: int = 160, height: int = 120, fov_h: float = np.radians(66)
    ):
        self.kin = RobotKinematics(
            with_movable_target(scene.xml, scene.target_pos, scene.target_yaw)
        )
        m = self.kin.mj_model
        self.width, self.height = width, height
        self.intrinsics = intrinsics_for(width, height, fov_h)
        self._rays = jnp.asarray(pixel_rays(width, height, self.intrinsics).reshape(-1, 3))
        names = [m.geom(g).name for g in range(m.ngeom)]
        body_names = [m.body(int(m.geom_bodyid[g])).name for g in range(m.ngeom)]
        kinds = [
            _kind(n) if b != "target" else KINDS.index("target")
            for n, b in zip(names, body_names, strict=True)
        ]
        self._kind = jnp.asarray(kinds, jnp.int32)
        self._type = jnp.asarray(m.geom_type, jnp.int32)
        self._size = jnp.asarray(m.geom_size, jnp.float32)
        rgba = np.array(m.geom_rgba, np.float32)
        for g in range(m.ngeom):  # material colour where the geom uses one
            if m.geom_matid[g] >= 0:
                rgba[g] = m.mat_rgba[m.geom_matid[g]]
        self._rgba = jnp.asarray(rgba)
        self.geom_names = names

    def render(self, x, y, yaw, pan, tilt, target_pos=None, target_yaw=None) -> Frame:
        """One frame for base pose (x, y, yaw) and pan, tilt (rad); traceable (jit/vmap).

        ``target_pos`` (f32[3], m) and ``target_yaw`` (rad) place the target cube; None keeps
        the scene's own target pose (or none)."""
        return self.render_with_geoms(x, y, yaw, pan, tilt, target_pos, target_yaw)[0]

    @property
    def target_geom(self) -> int:
        """Geom id of the target cube."""
        return self.geom_names.index("target_box")

    def render_with_geoms(
        self, x, y, yaw, pan, tilt, target_pos=None, target_yaw=None
    ) -> tuple[Frame, jax.Array]:
        """:meth:`render` plus the geom id hit by each pixel, i32[H, W] (-1 for none)."""
        mjx = mjx_module()
        if (target_pos is None) != (target_yaw is None):
            raise ValueError("give both target_pos and target_yaw, or neither")
        d = self.kin.data(x, y, yaw, pan, tilt, target_pos, target_yaw)
        cam = d.cam_xpos[self.kin.eye_id]
        xmat = d.cam_xmat[self.kin.eye_id]
        axes = jnp.stack([xmat[:, 0], xmat[:, 1], -xmat[:, 2]])
        world_dirs = jnp.matmul(self._rays, axes, precision=HIGH)  # (N, 3), camera z = 1
        unit = world_dirs / jnp.linalg.norm(world_dirs, axis=-1, keepdims=True)
        exclude = self.kin.robot_body_ids

        def cast(v):
            dist, geom = mjx.ray(self.kin.model, d, cam, v, bodyexclude=exclude)
            return jnp.asarray(dist, jnp.float32), jnp.asarray(geom, jnp.int32)

        dist, geom = jax.vmap(cast)(unit)
        hit = (geom >= 0) & (dist >= 0)
        g = jnp.maximum(geom, 0)
        point = cam + unit * dist[:, None]
        rot = d.geom_xmat[g].reshape(-1, 3, 3)
        local = jnp.einsum("nj,nji->ni", point - d.geom_xpos[g], rot, precision=HIGH)
        normal_local = _normals(self._type[g], self._size[g], local)
        normal = jnp.einsum("nij,nj->ni", rot, normal_local, precision=HIGH)
        normal = jnp.where(jnp.sum(normal * unit, -1, keepdims=True) > 0, -normal, normal)
        shade = 0.25 + 0.45 * jnp.maximum(normal @ jnp.asarray(LIGHT, jnp.float32), 0.0)
        shade = shade + 0.3 * jnp.abs(jnp.sum(normal * unit, -1))
        tex = _texture(self._kind[g], self._size[g], local)
        color = self._rgba[g, :3] * (tex * shade)[:, None]
        color = jnp.where(hit[:, None], jnp.clip(color, 0.0, 1.0), 0.0)
        zdepth = jnp.where(hit, dist * jnp.sum(unit * axes[2], axis=-1), jnp.nan)
        h, w = self.height, self.width
        frame = Frame(
            rgb=color.reshape(h, w, 3),
            depth=zdepth.reshape(h, w),
            intrinsics=jnp.asarray(self.intrinsics),
            cam_pos=cam,
            cam_axes=axes,
        )
        return frame, jnp.where(hit, geom, -1).reshape(h, w)


def _normals(gtype: jax.Array, size: jax.Array, local: jax.Array) -> jax.Array:
    """Outward unit normals f32[N, 3] in the geom frame at hit points ``local`` (MuJoCo types)."""
    # box: the axis where the point is closest to the face
    rel = jnp.abs(local) / jnp.maximum(size, 1e-9)
    axis = jnp.argmax(rel, axis=-1)
    box = jax.nn.one_hot(axis, 3) * jnp.sign(jnp.take_along_axis(local, axis[:, None], -1))
    sphere = local
    ellipsoid = local / jnp.maximum(size * size, 1e-12)
    capsule = local - jnp.stack(
        [
            jnp.zeros_like(local[:, 0]),
            jnp.zeros_like(local[:, 0]),
            jnp.clip(local[:, 2], -size[:, 1], size[:, 1]),
        ],
        -1,
    )
    plane = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 1.0]), local.shape)
    n = jnp.select(
        [gtype[:, None] == 0, gtype[:, None] == 2, gtype[:, None] == 3, gtype[:, None] == 4],
        [plane, sphere, capsule, ellipsoid],
        box,
    )
    return n / jnp.maximum(jnp.linalg.norm(n, axis=-1, keepdims=True), 1e-9)


def _texture(kind: jax.Array, size: jax.Array, local: jax.Array) -> jax.Array:
    """Procedural texture factor f32[N] from the hit point in the geom frame."""
    x, y, z = local[:, 0], local[:, 1], local[:, 2]
    floor = 0.8 + 0.2 * ((jnp.floor(x / 0.5) + jnp.floor(y / 0.5)) % 2)
    wall = 0.95 + 0.05 * jnp.sin(23.0 * x + 17.0 * y) * jnp.sin(19.0 * z)
    wood = 0.8 + 0.2 * jnp.sin(40.0 * (x + y) + 3.0 * jnp.sin(7.0 * z))
    fine = 0.85 + 0.15 * jnp.sign(jnp.sin(60.0 * x) * jnp.sin(60.0 * y) * jnp.sin(60.0 * z))
    # target: the recognizer's code on the front face (+x; y is right, z up for a camera facing
    # it), other faces plain
    front = x > size[:, 0] * 0.98
    code = face_code(y / size[:, 1], z / size[:, 2])
    target = jnp.where(front, jnp.where(code > 0, 1.0, 0.12), 0.9)
    return jnp.select(
        [kind == 1, kind == 2, kind == 3, kind == 4, kind == 5],
        [floor, wall, wood, fine, target],
        jnp.ones_like(x),
    )


def frame_images(frame: Frame, max_depth_m: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    """(BGR uint8 colour image, BGR uint8 colour-mapped depth image) of a frame, for people."""
    import cv2

    rgb = np.clip(np.asarray(frame.rgb), 0.0, 1.0)
    color = cv2.cvtColor((rgb * 255).round().astype(np.uint8), cv2.COLOR_RGB2BGR)
    depth = np.asarray(frame.depth)
    scaled = np.where(np.isfinite(depth), np.clip(depth / max_depth_m, 0, 1) * 255, 0).astype(
        np.uint8
    )
    depth_img = cv2.applyColorMap(255 - scaled, cv2.COLORMAP_VIRIDIS)
    depth_img[~np.isfinite(depth)] = 0
    return color, depth_img
