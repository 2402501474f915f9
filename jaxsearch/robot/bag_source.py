"""A camera source that reads a recorded ROS 1 bag, a ROS 2 bag or an MCAP file.

Pure Python (``rosbags``; ``pip install 'jaxsearch[ros]'``), no ROS installation.  Colour and
depth image topics (``sensor_msgs/Image`` or ``CompressedImage``, encodings in
:mod:`jaxsearch.robot.ros_msgs`) are paired by header stamp; intrinsics come from a
``CameraInfo`` topic (or are given); the camera's pose, where asked for, from the ``tf`` tree
(``/tf``, ``/tf_static``) and an optional pose topic (``nav_msgs/Odometry`` or
``geometry_msgs/PoseStamped``, entered into the same tree), looked up from ``world_frame`` to
``camera_frame`` (an optical frame) at the colour image's stamp: the latest transform of each
link at or before it (no interpolation).

``read()`` gives what every camera source gives, ``(rgb uint8 [H, W, 3], depth f32 [H, W] m,
NaN unknown, intrinsics f32[4])``; ``read_posed()`` adds ``(cam_pos f64[3] m, cam_axes f64[3, 3]
rows right, up, forward)`` or None without a pose.
"""

from __future__ import annotations

import bisect
import json
from collections import deque
from pathlib import Path

import numpy as np

from jaxsearch.errors import CameraError, SessionError, require_extra
from jaxsearch.robot import ros_msgs

TF_TOPICS = ("/tf", "/tf_static")


def session_from_bag(path) -> tuple[dict, list[dict]]:
    """(session.json, the decisions) of a bag written by
    :func:`jaxsearch.robot.bag_write.export_session`; SessionError for any other bag."""
    from jaxsearch.robot.bag_write import TOPICS

    highlevel = require_extra("rosbags.highlevel", "ros")
    typesys = require_extra("rosbags.typesys", "ros")
    wanted = {TOPICS["session"]: [], TOPICS["decision"]: []}
    store = typesys.get_typestore(typesys.Stores.LATEST)
    try:
        reader = highlevel.AnyReader([Path(path)], default_typestore=store)
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per format
        raise SessionError(f"bag {path} cannot be read: {exc}") from exc
    try:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, raw in reader.messages(connections=conns) if conns else ():
            text = reader.deserialize(raw, conn.msgtype).data
            try:
                wanted[conn.topic].append(json.loads(text))
            except json.JSONDecodeError as exc:
                raise SessionError(f"bag {path}: a {conn.topic} message is not JSON") from exc
    finally:
        reader.close()
    sessions, decisions = wanted[TOPICS["session"]], wanted[TOPICS["decision"]]
    if len(sessions) != 1 or not decisions:
        raise SessionError(
            f"bag {path} is not an exported session: it needs one {TOPICS['session']} message "
            f"and decisions on {TOPICS['decision']} (it has {len(sessions)} and {len(decisions)})"
        )
    return sessions[0], decisions


def is_bag(path) -> bool:
    """A ROS 1 ``.bag``, an ``.mcap`` file or a ROS 2 bag folder (with ``metadata.yaml``)."""
    path = Path(path)
    return path.suffix in (".bag", ".mcap") or (path / "metadata.yaml").is_file()


class TfTree:
    """Transforms parent <- child over time; :meth:`lookup` composes a chain at a stamp."""

    def __init__(self):
        self.parent: dict[str, str] = {}
        self.links: dict[str, tuple[list[int], list[np.ndarray]]] = {}

    def add(self, parent: str, child: str, stamp_ns: int, transform: np.ndarray) -> None:
        """``transform`` (4 x 4) maps ``child`` coordinates into ``parent``'s; static
        transforms take stamp -1 (valid at every time)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        if self.parent.get(child, parent) != parent:
            raise CameraError(
                f"tf: frame {child!r} has two parents ({self.parent[child]!r}, {parent!r})"
            )
        self.parent[child] = parent
        times, mats = self.links.setdefault(child, ([], []))
        i = bisect.bisect_right(times, stamp_ns)
        times.insert(i, stamp_ns)
        mats.insert(i, transform)

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """4 x 4 transform mapping ``source`` coordinates into ``target``'s at ``stamp_ns``."""
        target, source = target.lstrip("/"), source.lstrip("/")
        out, frame, seen = np.eye(4), source, {source}
        while frame != target:
            if frame not in self.parent:
                raise CameraError(
                    f"tf: no chain from {target!r} to {source!r} (it ends at {frame!r})"
                )
            times, mats = self.links[frame]
            i = bisect.bisect_right(times, stamp_ns) - 1
            if i < 0:
                raise CameraError(
                    f"tf: no transform {self.parent[frame]!r} <- {frame!r} at or before "
                    f"{stamp_ns * 1e-9:.3f} s"
                )
            out = mats[i] @ out
            frame = self.parent[frame]
            if frame in seen:
                raise CameraError(f"tf: the frames around {frame!r} form a loop")
            seen.add(frame)
        return out


class BagSource:
    """Frames from a recorded bag or MCAP file, in stamp order.

    Args:
        path: a ROS 1 ``.bag``, an ``.mcap`` file or a ROS 2 bag folder.
        color_topic, depth_topic: the image topics (depth registered to colour: same size).
        info_topic: a ``CameraInfo`` topic; or ``intrinsics`` (fx, fy, cx, cy) px in
            jaxsearch's convention (pixel centres at + 0.5).
        pose_topic: an ``Odometry`` or ``PoseStamped`` topic entered into the tf tree
            (``header.frame_id`` <- ``child_frame_id``, or ``pose_child_frame`` for a
            ``PoseStamped``); None: the tf topics alone.
        world_frame, camera_frame: the frames of the pose lookup; ``camera_frame`` None: no
            pose (``read_posed`` gives None; the session poses frames from its commands).
        depth_scale_m: metres per unit of 16-bit depth images.
        sync_s: the largest stamp difference of a colour and a depth image paired (s).
    """

    def __init__(
        self,
        path,
        color_topic: str,
        depth_topic: str,
        info_topic: str | None = None,
        intrinsics=None,
        pose_topic: str | None = None,
        world_frame: str = "map",
        camera_frame: str | None = None,
        pose_child_frame: str = "base_link",
        depth_scale_m: float = 0.001,
        sync_s: float = 0.02,
    ):
        highlevel = require_extra("rosbags.highlevel", "ros")
        typesys = require_extra("rosbags.typesys", "ros")
        self.path = Path(path)
        if not self.path.exists():
            raise CameraError(f"bag {self.path} does not exist")
        if (info_topic is None) == (intrinsics is None):
            raise CameraError("give the bag source either info_topic or intrinsics")
        if not depth_scale_m > 0 or not sync_s >= 0:
            raise CameraError(f"depth_scale_m = {depth_scale_m} must be > 0, sync_s >= 0")
        self.topics = {"color": color_topic, "depth": depth_topic, "info": info_topic}
        self.pose_topic, self.pose_child_frame = pose_topic, pose_child_frame
        self.world_frame, self.camera_frame = world_frame, camera_frame
        self.depth_scale_m, self.sync_ns = float(depth_scale_m), int(round(sync_s * 1e9))
        self.fixed_intrinsics = None if intrinsics is None else np.asarray(intrinsics, np.float64)
        self.tf = TfTree()
        self.dropped = 0  # images left without a partner within sync_s
        store = typesys.get_typestore(typesys.Stores.LATEST)
        try:
            self.reader = highlevel.AnyReader([self.path], default_typestore=store)
            self.reader.open()
        except Exception as exc:  # rosbags raises its own error types per format
            raise CameraError(f"bag {self.path} cannot be read: {exc}") from exc
        have = {c.topic for c in self.reader.connections}
        wanted = [t for t in (color_topic, depth_topic, info_topic, pose_topic) if t]
        for topic in wanted:
            if topic not in have:
                raise CameraError(
                    f"bag {self.path} has no topic {topic!r}; it has {', '.join(sorted(have))}"
                )
        topics = set(wanted) | (set(TF_TOPICS) & have if camera_frame else set())
        conns = [c for c in self.reader.connections if c.topic in topics]
        self._messages = self.reader.messages(connections=conns)
        self._color: deque = deque()
        self._depth: deque = deque()
        self._info = None
        self._log_ns, self._ended = -1, False
        self.index = 0

    def _decode(self, conn, raw):
        try:
            return self.reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise CameraError(f"{conn.topic}: a {conn.msgtype} message cannot be decoded") from exc

    def _take(self, topic: str, msgtype: str, msg) -> None:
        if topic in TF_TOPICS:
            static = -1 if topic == "/tf_static" else None
            for tr in msg.transforms:
                t = ros_msgs.transform_of(tr.transform.translation, tr.transform.rotation)
                when = static if static is not None else ros_msgs.stamp_ns(tr)
                self.tf.add(tr.header.frame_id, tr.child_frame_id, when, t)
        elif topic == self.pose_topic:
            pose = msg.pose.pose if hasattr(msg, "child_frame_id") else msg.pose
            child = getattr(msg, "child_frame_id", "") or self.pose_child_frame
            t = ros_msgs.transform_of(pose.position, pose.orientation)
            self.tf.add(msg.header.frame_id, child, ros_msgs.stamp_ns(msg), t)
        elif topic == self.topics["info"]:
            self._info = msg
        elif topic == self.topics["color"]:
            self._color.append((ros_msgs.stamp_ns(msg), msg, self._info))
        else:
            self._depth.append((ros_msgs.stamp_ns(msg), msg))

    def _pair(self):
        """The oldest colour and depth images within sync_s of each other, or None."""
        while self._color and self._depth:
            (tc, color, info), (td, depth) = self._color[0], self._depth[0]
            if abs(tc - td) <= self.sync_ns:
                self._color.popleft(), self._depth.popleft()
                return tc, color, info, depth
            (self._color if tc < td else self._depth).popleft()
            self.dropped += 1
        return None

    def _pull(self) -> bool:
        """Take the bag's next message (False at its end)."""
        item = next(self._messages, None)
        if item is None:
            self._ended = True
            return False
        conn, self._log_ns, raw = item
        self._take(conn.topic, conn.msgtype, self._decode(conn, raw))
        return True

    def read_posed(self):
        """(rgb, depth, intrinsics, pose or None) of the next frame; CameraError at the end."""
        pair = self._pair()
        while pair is None:
            if not self._pull():
                raise CameraError(f"bag {self.path} exhausted after {self.index} frames")
            pair = self._pair()
        stamp, color_msg, info, depth_msg = pair
        # transforms logged up to sync_s after the image still count for its pose
        while self.camera_frame is not None and not self._ended:
            if self._log_ns > stamp + self.sync_ns or not self._pull():
                break
        rgb = ros_msgs.color_image(color_msg, self.topics["color"])
        depth = ros_msgs.depth_image(depth_msg, self.topics["depth"], self.depth_scale_m)
        if depth.shape != rgb.shape[:2]:
            raise CameraError(
                f"{self.topics['depth']} is {depth.shape[1]} x {depth.shape[0]} px but "
                f"{self.topics['color']} is {rgb.shape[1]} x {rgb.shape[0]}: depth must be "
                "registered to colour"
            )
        if self.fixed_intrinsics is not None:
            intr = self.fixed_intrinsics
        elif info is None:
            raise CameraError(
                f"{self.topics['info']}: no CameraInfo at or before the colour image at "
                f"{stamp * 1e-9:.3f} s"
            )
        else:
            intr, size = ros_msgs.intrinsics(info, self.topics["info"])
            if size != (rgb.shape[1], rgb.shape[0]):
                raise CameraError(
                    f"{self.topics['info']} is for {size[0]} x {size[1]} px but the images are "
                    f"{rgb.shape[1]} x {rgb.shape[0]}"
                )
        pose = None
        if self.camera_frame is not None:
            t = self.tf.lookup(self.world_frame, self.camera_frame, stamp)
            pose = (t[:3, 3].copy(), ros_msgs.cam_axes_from_rotation(t[:3, :3]))
        self.index += 1
        return rgb, depth, intr.astype(np.float32), pose

    def read(self):
        """(rgb uint8 [H, W, 3], depth f32 [H, W] m, intrinsics f32[4]) of the next frame."""
        rgb, depth, intr, _ = self.read_posed()
        return rgb, depth, intr

    def close(self) -> None:
        self.reader.close()
