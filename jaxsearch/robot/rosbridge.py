"""A robot driven through a ROS bridge (rosbridge's JSON protocol over a websocket, with
``roslibpy``; ``pip install 'jaxsearch[ros]'``).

:class:`RosbridgeDriver` is a session :class:`~jaxsearch.robot.session.Driver`:

* ``point(pan, tilt)`` publishes a ``sensor_msgs/JointState`` (names ``pan_joint``,
  ``tilt_joint``; rad) on ``topics["pan_tilt"]`` and, where ``topics["pan_tilt_state"]`` is
  set, waits until the unit reports both angles within ``angle_tolerance_rad``;
* ``move_to`` publishes a ``geometry_msgs/PoseStamped`` goal (frame ``world_frame``) on
  ``topics["goal"]`` (Nav2's ``/goal_pose`` by default) and waits until the robot's pose on
  ``topics["pose"]`` (``PoseStamped`` or ``nav_msgs/Odometry``) is within
  ``position_tolerance_m`` and ``angle_tolerance_rad`` of it;
* ``capture()`` waits for a colour and a depth image (``topics["color"]``, ``["depth"]``;
  encodings as :mod:`jaxsearch.robot.ros_msgs`) both received after the last command (by
  arrival, so the robot's clock need not agree with ours) and stamped within ``sync_s`` of
  each other, with the latest ``CameraInfo`` (``["info"]``), and poses the frame from the
  robot's reported base pose and the commanded pan-tilt;
* ``pose()`` is the last reported base pose (x, y, yaw).

Every wait has ``timeout_s``; an unreachable bridge or a silent topic raises SessionError
saying what was awaited.  Messages arrive on roslibpy's thread and are handed over under a
lock.
"""

from __future__ import annotations

import base64
import threading
import time
from types import SimpleNamespace

import numpy as np

from jaxsearch import geometry
from jaxsearch.errors import SessionError, require_extra
from jaxsearch.frame import Frame
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.robot import ros_msgs

DEFAULT_TOPICS = {
    "pan_tilt": "/pan_tilt/command",
    "pan_tilt_state": None,
    "goal": "/goal_pose",
    "pose": "/robot_pose",
    "color": "/camera/color/image_raw",
    "depth": "/camera/depth/image_raw",
    "info": "/camera/color/camera_info",
}
MESSAGE_TYPES = {
    "pan_tilt": "sensor_msgs/JointState",
    "pan_tilt_state": "sensor_msgs/JointState",
    "goal": "geometry_msgs/PoseStamped",
    "color": "sensor_msgs/Image",
    "depth": "sensor_msgs/Image",
    "info": "sensor_msgs/CameraInfo",
}


def namespace(value):
    """A rosbridge JSON message as attribute objects (``msg.header.stamp.sec``); byte arrays
    (base64 strings in a ``data`` field) become uint8 arrays."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if key == "data" and isinstance(item, str):
                out[key] = np.frombuffer(base64.b64decode(item), np.uint8)
            elif key == "data" and isinstance(item, list):
                out[key] = np.asarray(item, np.uint8)
            else:
                out[key] = namespace(item)
        return SimpleNamespace(**out)
    if isinstance(value, list):
        return [namespace(v) for v in value]
    return value


def _yaw(q) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


def _angle_gap(a: float, b: float) -> float:
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


class RosbridgeDriver:
    """A robot behind a rosbridge server at ``ws://host:port`` (module docstring).

    Args:
        config: the session's :class:`~jaxsearch.config.StaticConfig`.
        camera_height_m: the camera's optical centre above the floor (m; the world's,
            ``Params.view.camera_height_m``).
        topics: overrides of :data:`DEFAULT_TOPICS`; ``pose_type`` ``"geometry_msgs/
            PoseStamped"`` (default) or ``"nav_msgs/Odometry"``.
        timeout_s: the longest wait for the bridge, a pose or a frame (s).
    """

    def __init__(
        self,
        config,
        host: str = "localhost",
        port: int = 9090,
        topics: dict | None = None,
        pose_type: str = "geometry_msgs/PoseStamped",
        world_frame: str = "map",
        timeout_s: float = 30.0,
        position_tolerance_m: float = 0.10,
        angle_tolerance_rad: float = 0.05,
        sync_s: float = 0.05,
        depth_scale_m: float = 0.001,
        camera_height_m: float = CAMERA_HEIGHT_M,
    ):
        roslibpy = require_extra("roslibpy", "ros")
        unknown = set(topics or {}) - set(DEFAULT_TOPICS)
        if unknown:
            raise SessionError(
                f"rosbridge topics: unknown key(s) {sorted(unknown)}; allowed "
                f"{', '.join(DEFAULT_TOPICS)}"
            )
        if pose_type not in ("geometry_msgs/PoseStamped", "nav_msgs/Odometry"):
            raise SessionError(
                f"rosbridge pose_type = {pose_type!r}; allowed geometry_msgs/PoseStamped, "
                "nav_msgs/Odometry"
            )
        if not timeout_s > 0:
            raise SessionError(f"rosbridge timeout_s = {timeout_s}; allowed > 0")
        self.config = config
        self.camera_height_m = float(camera_height_m)
        self.topics = {**DEFAULT_TOPICS, **(topics or {})}
        self.url, self.world_frame, self.timeout_s = f"ws://{host}:{port}", world_frame, timeout_s
        self.position_tol, self.angle_tol = position_tolerance_m, angle_tolerance_rad
        self.sync_ns, self.depth_scale_m = int(sync_s * 1e9), depth_scale_m
        self.pan = self.tilt = 0.0
        self._cond = threading.Condition()
        self._latest: dict[str, object] = {}
        self._images: dict[str, list] = {"color": [], "depth": []}
        self._arrived = 0  # messages received so far
        self._since = 0  # frames must arrive after this many (the last command, or frame)
        self.ros = roslibpy.Ros(host=host, port=port)
        try:
            self.ros.run(timeout=timeout_s)
        except Exception as exc:  # roslibpy's RosTimeoutError, or the transport's own
            self.ros.close()
            raise SessionError(
                f"rosbridge at {self.url} not reachable within {timeout_s:g} s ({exc}); is "
                "rosbridge_server running there?"
            ) from exc
        types = {**MESSAGE_TYPES, "pose": pose_type}
        self._topic = {
            key: roslibpy.Topic(self.ros, name, types[key])
            for key, name in self.topics.items()
            if name
        }
        for key in ("pose", "pan_tilt_state", "info", "color", "depth"):
            if key in self._topic:
                self._topic[key].subscribe(self._receiver(key))
        self._message = roslibpy.Message

    def _receiver(self, key: str):
        def receive(message: dict) -> None:
            msg = namespace(message)
            with self._cond:
                self._arrived += 1
                if key in self._images:
                    self._images[key].append((self._arrived, msg))
                    del self._images[key][:-8]  # the newest few are enough
                else:
                    self._latest[key] = msg
                self._cond.notify_all()

        return receive

    def _wait(self, ready, what: str):
        """ready() (called under the lock) until it returns non-None, or SessionError."""
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while (value := ready()) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise SessionError(
                        f"rosbridge at {self.url}: no {what} within {self.timeout_s:g} s"
                    )
                self._cond.wait(left)
        return value

    def _publish(self, key: str, msg: dict) -> None:
        with self._cond:
            self._since = self._arrived
        self._topic[key].publish(self._message(msg))

    def _stamp(self) -> dict:
        ns = time.time_ns()
        return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": self.world_frame}

    # -- the Driver protocol -------------------------------------------------------------
    def point(self, pan: float, tilt: float) -> None:
        self.pan, self.tilt = float(pan), float(tilt)
        self._publish(
            "pan_tilt",
            {
                "header": self._stamp(),
                "name": ["pan_joint", "tilt_joint"],
                "position": [self.pan, self.tilt],
                "velocity": [],
                "effort": [],
            },
        )
        if "pan_tilt_state" in self._topic:

            def there():
                state = self._latest.get("pan_tilt_state")
                if state is None:
                    return None
                angles = dict(zip(state.name, state.position, strict=False))
                got = (angles.get("pan_joint"), angles.get("tilt_joint"))
                if None in got:
                    return None
                ok = _angle_gap(got[0], self.pan) <= self.angle_tol
                return True if ok and _angle_gap(got[1], self.tilt) <= self.angle_tol else None

            self._wait(there, f"pan-tilt state at pan {self.pan:.3f}, tilt {self.tilt:.3f} rad")

    def _base_pose(self):
        msg = self._latest.get("pose")
        if msg is None:
            return None
        pose = msg.pose.pose if hasattr(msg, "child_frame_id") else msg.pose
        return float(pose.position.x), float(pose.position.y), _yaw(pose.orientation)

    def move_to(self, position: int, x: float, y: float, yaw: float) -> None:
        q = {"x": 0.0, "y": 0.0, "z": float(np.sin(yaw / 2)), "w": float(np.cos(yaw / 2))}
        goal = {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": q}
        self._publish("goal", {"header": self._stamp(), "pose": goal})

        def arrived():
            pose = self._base_pose()
            if pose is None:
                return None
            near = np.hypot(pose[0] - x, pose[1] - y) <= self.position_tol
            return True if near and _angle_gap(pose[2], yaw) <= self.angle_tol else None

        self._wait(
            arrived, f"pose at position {position} ({x:.2f}, {y:.2f}) m on {self.topics['pose']}"
        )

    def pose(self) -> tuple[float, float, float]:
        with self._cond:
            pose = self._base_pose()
        if pose is None:
            return self._wait(self._base_pose, f"robot pose on {self.topics['pose']}")
        return pose

    def capture(self) -> Frame:
        def pair():
            fresh = {k: [m for n, m in v if n > self._since] for k, v in self._images.items()}
            info = self._latest.get("info")
            for c in fresh["color"]:
                for d in fresh["depth"]:
                    if abs(ros_msgs.stamp_ns(c) - ros_msgs.stamp_ns(d)) <= self.sync_ns and info:
                        return c, d, info
            return None

        color, depth, info = self._wait(
            pair, f"colour and depth frames after the command on {self.topics['color']}, "
            f"{self.topics['depth']} (with {self.topics['info']})"
        )  # fmt: skip
        with self._cond:
            self._since = self._arrived  # the next capture takes a newer frame
        rgb = ros_msgs.color_image(color, self.topics["color"])
        metres = ros_msgs.depth_image(depth, self.topics["depth"], self.depth_scale_m)
        intr, _ = ros_msgs.intrinsics(info, self.topics["info"])
        x, y, yaw = self.pose()
        pos = geometry.camera_position(np.array([x, y], np.float32), self.camera_height_m)
        axes = geometry.camera_axes(np.float32(yaw), np.float32(self.pan), np.float32(self.tilt))
        return Frame.from_arrays(rgb, metres, intr, np.asarray(pos), np.asarray(axes))

    def camera_info(self) -> tuple[np.ndarray, tuple[int, int]]:
        """(intrinsics f64[4] px, (width, height)) of the camera, from its ``CameraInfo``
        topic (waits for the first message)."""
        info = self._wait(lambda: self._latest.get("info"), f"CameraInfo on {self.topics['info']}")
        return ros_msgs.intrinsics(info, self.topics["info"])

    def close(self) -> None:
        for topic in self._topic.values():
            if topic.is_subscribed:
                topic.unsubscribe()
        self.ros.close()
