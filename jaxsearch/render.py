"""Batched RGB-D frames from the robot's camera by ray casting MuJoCo primitives.

Each pixel casts one ray from the optical centre of the robot's camera ``eye``, whose pose is
the sensor model's (:meth:`Renderer.camera_pose`; MJX forward kinematics of the robot's MJCF
give the same, :class:`jaxsearch.scenes.robot.RobotKinematics`, tested).  The robot's own geoms
are excluded.  :func:`jaxsearch.raycast.cast` gives the distance and geom id of the first hit,
as ``mjx.ray`` does (tested pixel by pixel), but on plain arrays: it traces and compiles in a
fraction of ``mjx.ray``'s time and runs faster (``experiments/raycast_speed.py``).  Colour is
computed from the hit point in the hit geom's own frame:

* the geom's material colour times a procedural texture that depends on its kind (read off the geom
  name): floor tiles, wall plaster, wood grain on desks, tables and shelves, and a fine pattern on
  cabinets and chairs.  The target's front face (+x of its body) carries the recognizer's 4 x 4 code
  (:func:`jaxsearch.recognizer.face_code`), bright 1.0 and dark 0.12; its other faces are plain;
* Lambert shading with the analytic surface normal of the primitive: ambient 0.25, a fixed light
  0.45 and a camera headlight 0.3.

Depth is the z-depth along the optical axis in metres, NaN where no geom is hit.  The scene's
target is a mocap body (:func:`jaxsearch.scenes.mjcf_write.with_movable_target`), so frames are pure
functions of (x, y, yaw, pan, tilt, target position, target yaw): jit- and vmap-able.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import geometry, raycast
from jaxsearch.frame import Frame, intrinsics_for, pixel_rays
from jaxsearch.scenes.mjcf import SUPPORTED, Scene
from jaxsearch.scenes.mjcf_write import with_movable_target
from jaxsearch.scenes.robot import ROBOT_BODIES, with_robot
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
    """Ray-cast RGB-D frames of a scene with the robot in it.

    The scene's MJCF is compiled by MuJoCo once, with the robot and a movable target added;
    its geoms' poses at the default configuration become :class:`jaxsearch.raycast.Primitives`
    (the robot's geoms left out: no ray hits the robot).  A frame then needs only the camera
    pose, which is the sensor model's (:func:`jaxsearch.geometry.camera_axes` at the eye's
    height; MJX forward kinematics of the robot give the same, as a test checks), and the
    target's pose.
    """

    def __init__(
        self, scene: Scene, width: int = 160, height: int = 120, fov_h: float = np.radians(66)
    ):
        import mujoco

        xml = with_robot(with_movable_target(scene.xml, scene.target_pos, scene.target_yaw))
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        eye = m.camera("eye").id
        if np.abs(d.cam_xpos[eye, :2]).max() > 1e-9:
            raise ValueError("the robot's eye camera must sit on its pan axis")
        self.eye_height_m = float(d.cam_xpos[eye, 2])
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
        self._target = names.index("target_box")
        t = self._target  # placed per frame at its body's pose, where with_movable_target puts it
        if np.abs(m.geom_pos[t]).max() > 1e-9 or not np.allclose(m.geom_quat[t], [1, 0, 0, 0]):
            raise ValueError("the target cube must sit at its body's origin, unrotated")
        self._xpos = jnp.asarray(d.geom_xpos, jnp.float32)
        self._xmat = jnp.asarray(d.geom_xmat.reshape(-1, 3, 3), jnp.float32)
        robot = {m.body(n).id for n in ROBOT_BODIES}
        # every geom but the robot's and the transparent ones (mjx.ray skips those too)
        cast_ids = [
            g for g in range(m.ngeom) if int(m.geom_bodyid[g]) not in robot and rgba[g, 3] != 0
        ]
        self.primitives = scene_primitives(m, d, cast_ids)
        self.box_geom("target_box")  # the target is a visible box that frames may move

    def render(self, x, y, yaw, pan, tilt, target_pos=None, target_yaw=None) -> Frame:
        """One frame for base pose (x, y, yaw) and pan, tilt (rad); traceable (jit/vmap).

        ``target_pos`` (f32[3], m) and ``target_yaw`` (rad) place the target cube; None keeps
        the scene's own target pose (or none)."""
        return self.render_with_geoms(x, y, yaw, pan, tilt, target_pos, target_yaw)[0]

    @property
    def target_geom(self) -> int:
        """Geom id of the target cube."""
        return self._target

    def camera_pose(self, x, y, yaw, pan, tilt) -> tuple[jax.Array, jax.Array]:
        """Optical centre f32[3] (m) and axes f32[3, 3] (rows right, up, forward) of the eye."""
        f32 = jnp.float32
        cam = jnp.stack([jnp.asarray(x, f32), jnp.asarray(y, f32), f32(self.eye_height_m)])
        return cam, geometry.camera_axes(
            jnp.asarray(yaw, f32), jnp.asarray(pan, f32), jnp.asarray(tilt, f32)
        )

    def environment_depth(self, x, y, yaw, pan, tilt) -> jax.Array:
        """f32[H, W] z-depth (m; NaN where nothing is hit) of the scene without the target
        cube, from base pose (x, y, yaw) and pan, tilt (rad): what a map of the environment
        is made from (unknown-boundary search maps the scene, not the target).  Traceable."""
        cam, axes = self.camera_pose(x, y, yaw, pan, tilt)
        slot = np.asarray(next(g for g in self.primitives if g.kind == raycast.BOX).ids).tolist()
        slot = slot.index(self._target)
        prims = tuple(
            dataclasses.replace(g, active=g.active.at[slot].set(False))
            if g.kind == raycast.BOX
            else g
            for g in self.primitives
        )
        unit, along = self._unit_rays(axes)
        dist, geom = raycast.cast(prims, cam, unit)
        return jnp.where(geom >= 0, dist * along, jnp.nan).reshape(self.height, self.width)

    def _unit_rays(self, axes: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(f32[H * W, 3] unit pixel rays in the world, f32[H * W] their cosine to the optical
        axis) for camera ``axes``."""
        world_dirs = jnp.matmul(self._rays, axes, precision=HIGH)  # (N, 3), camera z = 1
        unit = world_dirs / jnp.linalg.norm(world_dirs, axis=-1, keepdims=True)
        return unit, jnp.sum(unit * axes[2], axis=-1)

    def box_geom(self, name: str) -> int:
        """Geom id of the scene's box geom ``name`` (one that ``boxes`` may move)."""
        if name not in self.geom_names:
            raise ValueError(f"box {name!r}: no geom of that name in the scene")
        g = self.geom_names.index(name)
        box = next(b for b in self.primitives if b.kind == raycast.BOX)
        if g not in np.asarray(box.ids).tolist():
            raise ValueError(f"box {name!r}: the geom is not a visible box")
        return g

    def render_with_geoms(
        self, x, y, yaw, pan, tilt, target_pos=None, target_yaw=None, boxes=()
    ) -> tuple[Frame, jax.Array]:
        """:meth:`render` plus the geom id hit by each pixel, i32[H, W] (-1 for none).

        ``boxes``: (geom id, f32[3] centre (m), yaw (rad)) of other box geoms to move for this
        frame (ids from :meth:`box_geom`; e.g. the calibration hall's occluder)."""
        if (target_pos is None) != (target_yaw is None):
            raise ValueError("give both target_pos and target_yaw, or neither")
        cam, axes = self.camera_pose(x, y, yaw, pan, tilt)
        prims, xpos, xmat = self.primitives, self._xpos, self._xmat
        moves = list(boxes)
        if target_pos is not None:
            moves.append((self._target, target_pos, target_yaw))
        box_ids = np.asarray(next(g for g in prims if g.kind == raycast.BOX).ids).tolist()
        for geom, p, y_ in moves:
            pos = jnp.asarray(p, jnp.float32)
            rot = _yaw_matrix(jnp.asarray(y_, jnp.float32))
            prims = tuple(_place(g, box_ids.index(geom), pos, rot) for g in prims)
            xpos = xpos.at[geom].set(pos)
            xmat = xmat.at[geom].set(rot)
        unit, along = self._unit_rays(axes)
        dist, geom = raycast.cast(prims, cam, unit)
        hit = geom >= 0
        g = jnp.maximum(geom, 0)
        point = cam + unit * dist[:, None]
        rot = xmat[g]
        local = jnp.einsum("nj,nji->ni", point - xpos[g], rot, precision=HIGH)
        normal_local = _normals(self._type[g], self._size[g], local)
        normal = jnp.einsum("nij,nj->ni", rot, normal_local, precision=HIGH)
        normal = jnp.where(jnp.sum(normal * unit, -1, keepdims=True) > 0, -normal, normal)
        shade = 0.25 + 0.45 * jnp.maximum(
            jnp.matmul(normal, jnp.asarray(LIGHT, jnp.float32), precision=HIGH), 0.0
        )
        shade = shade + 0.3 * jnp.abs(jnp.sum(normal * unit, -1))
        tex = _texture(self._kind[g], self._size[g], local)
        color = self._rgba[g, :3] * (tex * shade)[:, None]
        color = jnp.where(hit[:, None], jnp.clip(color, 0.0, 1.0), 0.0)
        zdepth = jnp.where(hit, dist * along, jnp.nan)
        h, w = self.height, self.width
        frame = Frame(
            rgb=color.reshape(h, w, 3),
            depth=zdepth.reshape(h, w),
            intrinsics=jnp.asarray(self.intrinsics),
            cam_pos=cam,
            cam_axes=axes,
        )
        return frame, jnp.where(hit, geom, -1).reshape(h, w)


def scene_primitives(m, d, geom_ids: list[int]) -> raycast.Primitives:
    """The geoms ``geom_ids`` of MuJoCo model ``m`` at the poses of data ``d`` (after
    kinematics), one :class:`jaxsearch.raycast.Group` per type in MuJoCo's type order."""
    from jaxsearch.errors import SceneError

    unsupported = [m.geom(g).name for g in geom_ids if int(m.geom_type[g]) not in raycast.TYPES]
    if unsupported:
        raise SceneError(f"geoms {unsupported}: only {SUPPORTED} can be rendered")
    out = []
    for kind in raycast.TYPES:
        ids = [g for g in geom_ids if int(m.geom_type[g]) == kind]
        if ids:
            rot = d.geom_xmat[ids].reshape(-1, 3, 3)
            out.append(raycast.group(kind, ids, m.geom_size[ids], d.geom_xpos[ids], rot))
    return tuple(out)


def _yaw_matrix(yaw: jax.Array) -> jax.Array:
    """f32[3, 3] rotation by ``yaw`` (rad) about +z (columns: the turned frame's axes)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, zero]), jnp.stack([s, c, zero]),
                      jnp.stack([zero, zero, one])])  # fmt: skip


def _place(g: raycast.Group, slot: int, pos: jax.Array, rot: jax.Array) -> raycast.Group:
    """The box group with its ``slot``-th geom moved to ``pos``, ``rot``."""
    if g.kind != raycast.BOX:
        return g
    return dataclasses.replace(g, pos=g.pos.at[slot].set(pos), rot=g.rot.at[slot].set(rot))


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
