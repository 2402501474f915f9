"""Writing ROS bags and MCAP files (``rosbags``; ``pip install 'jaxsearch[ros]'``), and a
session folder exported as one.

:class:`BagWriter` writes standard ROS messages built from arrays to any of four containers
(``format``): ``"mcap"`` one ``.mcap`` file (ROS 2 messages, opens in Foxglove or any MCAP
tool), ``"ros2"`` a ROS 2 bag folder with MCAP storage, ``"ros2-sqlite3"`` one with SQLite
storage, ``"ros1"`` a ROS 1 ``.bag``.  Every write goes to a temporary name first, renamed when
the bag is closed, so that an interrupted export leaves no half bag under the asked name.

:func:`export_session` writes a session folder (:mod:`jaxsearch.robot.session`) as a bag whose
replay (:func:`jaxsearch.robot.drivers.replay`) makes the session's decisions again.  Topics
(``TOPICS``), stamps on the session's clock (its ``time_s`` after each decision, plus the
decision's index in nanoseconds so that stamps strictly increase):

* ``/jaxsearch/session`` (``std_msgs/String``): ``session.json``, once, first;
* per look: ``/tf`` (``map`` <- ``base_link``, the robot's pose; ``map`` <- ``camera_optical``,
  the camera's), then ``/camera/color/camera_info``, ``/camera/color/image_raw`` (rgb8, the
  stored 8-bit frame) and ``/camera/depth/image_raw`` (16UC1 millimetres, as stored);
* per decision: ``/robot/pose`` (``geometry_msgs/PoseStamped``), ``/jaxsearch/decision``
  (``std_msgs/String``, its JSON line) and ``/jaxsearch/belief`` (``sensor_msgs/PointCloud2``:
  float32 x, y, z, the admissible voxels' centres in m, and p, their probability after the
  decision, in the session's voxel order).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from jaxsearch.errors import SessionError, require_extra
from jaxsearch.robot import ros_msgs

FORMATS = ("mcap", "ros2", "ros2-sqlite3", "ros1")
TOPICS = {
    "session": "/jaxsearch/session",
    "decision": "/jaxsearch/decision",
    "belief": "/jaxsearch/belief",
    "color": "/camera/color/image_raw",
    "depth": "/camera/depth/image_raw",
    "info": "/camera/color/camera_info",
    "pose": "/robot/pose",
    "tf": "/tf",
}
FRAMES = {"world": "map", "base": "base_link", "camera": "camera_optical"}
_TYPES = {
    "string": "std_msgs/msg/String",
    "image": "sensor_msgs/msg/Image",
    "compressed": "sensor_msgs/msg/CompressedImage",
    "info": "sensor_msgs/msg/CameraInfo",
    "tf": "tf2_msgs/msg/TFMessage",
    "pose": "geometry_msgs/msg/PoseStamped",
    "odometry": "nav_msgs/msg/Odometry",
    "cloud": "sensor_msgs/msg/PointCloud2",
}


def yaw_quaternion(yaw: float) -> np.ndarray:
    """(x, y, z, w) of a turn by ``yaw`` (rad) about the world's z axis."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


class BagWriter:
    """Messages of standard ROS types into a bag (see the module docstring for ``format``).

    ``write_*`` take a topic, a stamp in integer nanoseconds and arrays; a topic's type is
    fixed by its first message.  Use as a context manager (or call :meth:`close`)."""

    def __init__(self, path, format: str = "mcap"):
        if format not in FORMATS:
            raise SessionError(f"bag format {format!r}; allowed {', '.join(FORMATS)}")
        typesys = require_extra("rosbags.typesys", "ros")
        self.path, self.format = Path(path), format
        if self.path.exists():
            raise SessionError(f"{self.path} exists; choose a new bag name")
        self.ros1 = format == "ros1"
        store = typesys.Stores.ROS1_NOETIC if self.ros1 else typesys.Stores.LATEST
        self.store = typesys.get_typestore(store)
        if "tf2_msgs/msg/TFMessage" not in self.store.types:  # ROS 1's store lacks it
            tf = typesys.get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
            self.store.register(tf)
        self.tmp = self.path.with_name(self.path.name + ".partial")
        if self.tmp.is_dir():  # a partial export of an earlier, interrupted try
            shutil.rmtree(self.tmp)
        elif self.tmp.exists():
            self.tmp.unlink()
        if self.ros1:
            self.writer = require_extra("rosbags.rosbag1", "ros").Writer(self.tmp)
        else:
            rosbag2 = require_extra("rosbags.rosbag2", "ros")
            plugin = rosbag2.StoragePlugin.SQLITE3 if format == "ros2-sqlite3" else None
            plugin = plugin or rosbag2.StoragePlugin.MCAP
            self.writer = rosbag2.Writer(self.tmp, version=9, storage_plugin=plugin)
        self.writer.open()
        self.connections: dict[str, object] = {}

    # -- messages -------------------------------------------------------------------------
    def _t(self, name: str):
        return self.store.types[_TYPES.get(name, name)]

    def _header(self, stamp_ns: int, frame_id: str):
        time = self._t("builtin_interfaces/msg/Time")(
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )
        extra = {"seq": 0} if self.ros1 else {}
        return self._t("std_msgs/msg/Header")(stamp=time, frame_id=frame_id, **extra)

    def _pose(self, position, quaternion):
        g = "geometry_msgs/msg/"
        return self._t(g + "Pose")(
            position=self._t(g + "Point")(*(float(v) for v in position)),
            orientation=self._t(g + "Quaternion")(*(float(v) for v in quaternion)),
        )

    def _write(self, topic: str, kind: str, stamp_ns: int, msg) -> None:
        msgtype = _TYPES.get(kind, kind)
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.writer.add_connection(topic, msgtype, typestore=self.store)
            self.connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise SessionError(f"topic {topic} holds {conn.msgtype}, not {msgtype}")
        serialize = self.store.serialize_ros1 if self.ros1 else self.store.serialize_cdr
        self.writer.write(conn, int(stamp_ns), serialize(msg, msgtype))

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        self._write(topic, "string", stamp_ns, self._t("string")(data=text))

    def write_image(
        self, topic: str, stamp_ns: int, pixels: np.ndarray, encoding: str, frame_id: str = ""
    ) -> None:
        """``pixels`` [H, W] or [H, W, C] of the encoding's dtype (rgb8: uint8 RGB, 16UC1:
        uint16, 32FC1: float32)."""
        px = np.ascontiguousarray(pixels)
        h, w = px.shape[:2]
        msg = self._t("image")(
            header=self._header(stamp_ns, frame_id or FRAMES["camera"]),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=px.nbytes // h,
            data=px.view(np.uint8).reshape(-1),
        )
        self._write(topic, "image", stamp_ns, msg)

    def write_compressed(self, topic: str, stamp_ns: int, data: bytes, fmt: str) -> None:
        msg = self._t("compressed")(
            header=self._header(stamp_ns, FRAMES["camera"]),
            format=fmt,
            data=np.frombuffer(data, np.uint8).copy(),
        )
        self._write(topic, "compressed", stamp_ns, msg)

    def write_camera_info(self, topic: str, stamp_ns: int, intrinsics, width: int, height: int):
        """``intrinsics`` (fx, fy, cx, cy) px in jaxsearch's convention (pixel centres at
        + 0.5; ROS's K puts them at integers)."""
        fx, fy, cx, cy = (float(v) for v in intrinsics)
        k = np.array([fx, 0, cx - 0.5, 0, fy, cy - 0.5, 0, 0, 1], np.float64)
        p = np.array([fx, 0, cx - 0.5, 0, 0, fy, cy - 0.5, 0, 0, 0, 1, 0], np.float64)
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        arrays = dict(zip(names, (np.zeros(5), k, np.eye(3).reshape(-1), p), strict=True))
        roi = self._t("sensor_msgs/msg/RegionOfInterest")(
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        msg = self._t("info")(
            header=self._header(stamp_ns, FRAMES["camera"]),
            height=int(height),
            width=int(width),
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **arrays,
        )
        self._write(topic, "info", stamp_ns, msg)

    def write_tf(self, stamp_ns: int, transforms, topic: str = "/tf") -> None:
        """``transforms``: (parent, child, translation [3] m, quaternion (x, y, z, w))."""
        g = "geometry_msgs/msg/"
        out = []
        for parent, child, t, q in transforms:
            tr = self._t(g + "Transform")(
                translation=self._t(g + "Vector3")(*(float(v) for v in t)),
                rotation=self._t(g + "Quaternion")(*(float(v) for v in q)),
            )
            out.append(
                self._t(g + "TransformStamped")(
                    header=self._header(stamp_ns, parent), child_frame_id=child, transform=tr
                )
            )
        self._write(topic, "tf", stamp_ns, self._t("tf")(transforms=out))

    def write_pose(self, topic: str, stamp_ns: int, position, quaternion, frame_id: str = "map"):
        msg = self._t("pose")(
            header=self._header(stamp_ns, frame_id), pose=self._pose(position, quaternion)
        )
        self._write(topic, "pose", stamp_ns, msg)

    def write_odometry(
        self, topic: str, stamp_ns: int, position, quaternion, frame_id: str, child: str
    ) -> None:
        g = "geometry_msgs/msg/"
        zero3 = self._t(g + "Vector3")(0.0, 0.0, 0.0)
        msg = self._t("odometry")(
            header=self._header(stamp_ns, frame_id),
            child_frame_id=child,
            pose=self._t(g + "PoseWithCovariance")(
                pose=self._pose(position, quaternion), covariance=np.zeros(36)
            ),
            twist=self._t(g + "TwistWithCovariance")(
                twist=self._t(g + "Twist")(linear=zero3, angular=zero3), covariance=np.zeros(36)
            ),
        )
        self._write(topic, "odometry", stamp_ns, msg)

    def write_cloud(self, topic: str, stamp_ns: int, points: np.ndarray, values: np.ndarray):
        """A ``PointCloud2`` of float32 fields x, y, z (``points`` [N, 3] m) and p
        (``values`` [N])."""
        n = len(points)
        rec = np.empty(n, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("p", "<f4")])
        for i, name in enumerate("xyz"):
            rec[name] = points[:, i]
        rec["p"] = values
        field = self._t("sensor_msgs/msg/PointField")
        fields = [field(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyzp")]
        msg = self._t("cloud")(
            header=self._header(stamp_ns, FRAMES["world"]),
            height=1,
            width=n,
            fields=fields,
            is_bigendian=False,
            point_step=16,
            row_step=16 * n,
            data=rec.view(np.uint8).reshape(-1),
            is_dense=True,
        )
        self._write(topic, "cloud", stamp_ns, msg)

    # -- closing --------------------------------------------------------------------------
    def close(self) -> Path:
        """Finish the bag and move it to its name; returns the path."""
        self.writer.close()
        if self.format == "mcap":  # the folder's one .mcap file, alone
            inner = next(self.tmp.glob("*.mcap"))
            inner.replace(self.path)
            shutil.rmtree(self.tmp)
        else:
            self.tmp.replace(self.path)
        return self.path

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, kind, *_) -> None:
        if kind is None:
            self.close()
        else:  # a failed export leaves nothing under the asked name
            try:
                self.writer.close()
            finally:
                shutil.rmtree(self.tmp, ignore_errors=True)


def _stamp(decision: dict) -> int:
    return int(round(float(decision["time_s"]) * 1e9)) + int(decision["step"])


def export_session(folder, out, format: str = "mcap", belief: bool = True) -> Path:
    """Write the session folder ``folder`` as a bag ``out`` (topics in the module docstring);
    returns its path.  SessionError for a folder that is not a complete session."""
    from jaxsearch.robot.session import SessionLog

    require_extra("rosbags.rosbag2", "ros")  # before any work
    log = SessionLog(folder)
    meta, decisions = log.meta, log.decisions()
    if not decisions:
        raise SessionError(f"{log.folder / 'decisions.jsonl'} holds no decision: nothing to export")
    if log.torn_line is not None:
        raise SessionError(f"{log.folder / 'decisions.jsonl'}: its last line is torn")
    voxels = log.voxels() if belief else None
    for d in decisions:
        missing = {"step", "kind", "time_s"} - set(d)
        if missing:
            raise SessionError(f"{log.folder / 'decisions.jsonl'}: a line lacks {sorted(missing)}")
    with BagWriter(out, format) as bag:
        bag.write_string(TOPICS["session"], 0, json.dumps(meta))
        for d in decisions:
            t = _stamp(d)
            x, y, yaw = d.get("pose", [0.0, 0.0, 0.0])
            base = (FRAMES["world"], FRAMES["base"], [x, y, 0.0], yaw_quaternion(yaw))
            if d["kind"] == "look":
                if "camera_pos" not in d:
                    raise SessionError(
                        f"{log.folder}: decision {d['step']} has no camera pose (a session "
                        "logged before poses were logged); record it again"
                    )
                r = ros_msgs.optical_rotation(d["camera_axes"])
                cam = (FRAMES["world"], FRAMES["camera"], d["camera_pos"])
                bag.write_tf(t, [base, (*cam, ros_msgs.quat_from_matrix(r))])
                rgb, mm = log.frame_pixels(d["step"])
                intr = meta["intrinsics"]
                bag.write_camera_info(TOPICS["info"], t, intr, rgb.shape[1], rgb.shape[0])
                bag.write_image(TOPICS["color"], t, rgb, "rgb8")
                bag.write_image(TOPICS["depth"], t, mm, "16UC1")
            else:
                bag.write_tf(t, [base])
            bag.write_pose(TOPICS["pose"], t, base[2], base[3])
            bag.write_string(TOPICS["decision"], t, json.dumps(d))
            if voxels is not None:
                p = np.load(log.folder / "belief" / f"{d['step']:04d}.npz")["p"]
                bag.write_cloud(TOPICS["belief"], t, voxels, p)
    return Path(out)
