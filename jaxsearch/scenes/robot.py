"""The robot: a Pioneer-3-like differential-drive base with a pan-tilt unit and a stereo camera.

MJCF dimensions follow DESIGN.md section 3.  The base footprint fits the 0.35 m radius and the
optical centre sits at 0.72 m on the pan and tilt axes.  The stereo pair (baseline 0.1195 m) is
``left`` and ``right``, and ``eye`` is the cyclopean camera between them, which the renderer and
the sensor model use.  Planar joints ``base_x``, ``base_y`` and ``base_yaw`` place the base; the
pan joint turns about +z, and the tilt joint turns about -y so that positive tilt looks up.  All
robot geoms are in geom group 3 and their bodies are excluded from ray casting.

:class:`RobotKinematics` gives the camera pose from MJX forward kinematics of (x, y, yaw, pan,
tilt), so the scene's robot and the sensor model's camera cannot disagree (tested against
:func:`jaxsearch.geometry.camera_axes`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def mjx_module():
    """``mujoco.mjx``, imported without the two "Failed to import warp" lines that mujoco-mjx
    prints to stdout where the optional MuJoCo Warp is absent (other output passes through)."""
    import contextlib
    import io
    import sys

    if "mujoco.mjx" not in sys.modules:
        caught = io.StringIO()
        with contextlib.redirect_stdout(caught):
            import mujoco.mjx  # noqa: F401
        kept = [x for x in caught.getvalue().splitlines() if "import warp" not in x and
                "import mujoco_warp" not in x]  # fmt: skip
        if kept:
            print("\n".join(kept))
    return sys.modules["mujoco.mjx"]


CAMERA_HEIGHT_M = 0.72
BASELINE_M = 0.1195
ROBOT_BODIES = ("robot", "mast", "pan_link", "tilt_link")

ROBOT_MJCF = f"""
    <body name="robot" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_y" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1"/>
      <geom name="chassis" type="box" size="0.22 0.19 0.11" pos="0 0 0.16" rgba="0.7 0.1 0.1 1"
            group="3" mass="9"/>
      <geom name="wheel_l" type="box" size="0.11 0.03 0.11" pos="0 0.22 0.11" group="3" mass="1"/>
      <geom name="wheel_r" type="box" size="0.11 0.03 0.11" pos="0 -0.22 0.11" group="3" mass="1"/>
      <body name="mast" pos="0 0 0.27">
        <geom name="mast" type="box" size="0.03 0.03 0.19" pos="0 0 0.19" group="3" mass="0.5"/>
        <body name="pan_link" pos="0 0 {CAMERA_HEIGHT_M - 0.27}">
          <joint name="pan" type="hinge" axis="0 0 1"/>
          <geom name="pan_unit" type="box" size="0.03 0.03 0.02" pos="0 0 -0.04" group="3"
                mass="0.2"/>
          <body name="tilt_link">
            <joint name="tilt" type="hinge" axis="0 -1 0"/>
            <geom name="camera_body" type="box" size="0.02 0.08 0.02" pos="-0.03 0 0" group="3"
                  mass="0.2"/>
            <camera name="eye" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="50"/>
            <camera name="left" pos="0 {BASELINE_M / 2} 0" xyaxes="0 -1 0 0 0 1" fovy="50"/>
            <camera name="right" pos="0 {-BASELINE_M / 2} 0" xyaxes="0 -1 0 0 0 1" fovy="50"/>
          </body>
        </body>
      </body>
    </body>
"""


def with_robot(scene_xml: str) -> str:
    """The scene's MJCF with the robot added to its worldbody."""
    if "</worldbody>" not in scene_xml:
        raise ValueError("scene MJCF has no <worldbody>")
    head, tail = scene_xml.rsplit("</worldbody>", 1)
    return head + ROBOT_MJCF + "</worldbody>" + tail


class RobotKinematics:
    """MJX forward kinematics of the robot in a scene: camera poses from base pose, pan, tilt."""

    def __init__(self, scene_xml: str):
        import mujoco

        mjx = mjx_module()
        self.mj_model = mujoco.MjModel.from_xml_string(with_robot(scene_xml))
        self.model = mjx.put_model(self.mj_model)
        self._data = mjx.make_data(self.mj_model)
        m = self.mj_model
        self._qadr = np.array(
            [m.jnt_qposadr[m.joint(n).id] for n in ("base_x", "base_y", "base_yaw", "pan", "tilt")]
        )
        self.eye_id = m.camera("eye").id
        names = [m.body(i).name for i in range(m.nbody)]
        self.target_mocap_id = (
            int(m.body_mocapid[names.index("target")]) if "target" in names else -1
        )
        self.has_mocap_target = self.target_mocap_id >= 0
        self.robot_body_ids = tuple(int(m.body(n).id) for n in ROBOT_BODIES)

    def data(self, x, y, yaw, pan, tilt, target_pos=None, target_yaw=None):
        """MJX data after forward kinematics for one robot configuration (traceable).

        ``target_pos`` (f32[3], m) and ``target_yaw`` (rad) move a mocap ``target`` body (see
        :func:`jaxsearch.scenes.mjcf_write.with_movable_target`); None keeps its default pose."""
        mjx = mjx_module()
        qpos = self._data.qpos.at[jnp.asarray(self._qadr)].set(
            jnp.stack([jnp.asarray(v, jnp.float32) for v in (x, y, yaw, pan, tilt)])
        )
        data = self._data.replace(qpos=qpos)
        if target_pos is not None:
            if not self.has_mocap_target:
                raise ValueError("this scene has no movable target (use with_movable_target)")
            half = 0.5 * jnp.asarray(target_yaw, jnp.float32)
            quat = jnp.stack([jnp.cos(half), 0.0 * half, 0.0 * half, jnp.sin(half)])
            data = data.replace(
                mocap_pos=data.mocap_pos.at[self.target_mocap_id].set(
                    jnp.asarray(target_pos, jnp.float32)
                ),
                mocap_quat=data.mocap_quat.at[self.target_mocap_id].set(quat),
            )
        d = mjx.kinematics(self.model, data)
        return mjx.camlight(self.model, d)

    def camera_pose(self, x, y, yaw, pan, tilt) -> tuple[jax.Array, jax.Array]:
        """Optical centre f32[3] and axes f32[3, 3] (rows right, up, forward) of camera ``eye``."""
        d = self.data(x, y, yaw, pan, tilt)
        xmat = d.cam_xmat[self.eye_id]
        axes = jnp.stack([xmat[:, 0], xmat[:, 1], -xmat[:, 2]])  # MuJoCo cameras look along -z
        return d.cam_xpos[self.eye_id], axes
