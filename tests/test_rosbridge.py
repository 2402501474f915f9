"""The ROS bridge driver against a rosbridge-protocol server written for the tests
(``rosbridge_fake``: JSON over a websocket on localhost; the real server needs ROS)."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from rosbridge_fake import FakeRosbridge, camera_info_msg, image_msg, pose_msg

from jaxsearch import geometry
from jaxsearch.config import StaticConfig
from jaxsearch.errors import SessionError
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.robot.rosbridge import RosbridgeDriver

CONFIG = StaticConfig()
INTR = [40.0, 41.0, 16.0, 12.0]


class Robot:
    """Plays a robot: a goal moves it there at once (pose published), a pan-tilt command is
    reported back and followed by a fresh colour + depth frame."""

    def __init__(self, rng, answer_goals=True, frames=True):
        self.rng, self.answer_goals, self.frames = rng, answer_goals, frames
        self.sent: list[tuple[np.ndarray, np.ndarray]] = []
        self.server = FakeRosbridge(self.on_publish)

    def on_publish(self, topic, msg):
        s = self.server
        if topic == "/goal_pose" and self.answer_goals:
            p, q = msg["pose"]["position"], msg["pose"]["orientation"]
            s.publish("/robot_pose", pose_msg(p["x"], p["y"], 2 * np.arctan2(q["z"], q["w"])))
        elif topic == "/pan_tilt/command":
            s.publish("/pan_tilt/state", {"name": msg["name"], "position": msg["position"]})
            if self.frames:
                rgb = self.rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
                mm = self.rng.integers(0, 5000, (24, 32), dtype=np.uint16)
                self.sent.append((rgb, mm))
                s.publish("/camera/color/camera_info", camera_info_msg(INTR, 32, 24))
                color = image_msg(rgb, "rgb8")
                s.publish("/camera/color/image_raw", color)
                s.publish(
                    "/camera/depth/image_raw", image_msg(mm, "16UC1") | {"header": color["header"]}
                )


@pytest.fixture
def robot(fresh_seed):
    r = Robot(np.random.default_rng(fresh_seed))
    yield r
    r.server.close()


def _driver(port, **kw):
    topics = {"pan_tilt_state": "/pan_tilt/state"}
    return RosbridgeDriver(CONFIG, port=port, topics=topics, **kw)


def test_commands_poses_and_frames_go_through_the_bridge(robot):
    drv = _driver(robot.server.port, timeout_s=10)
    robot.server.wait_subscribed("/robot_pose")
    robot.server.publish("/robot_pose", pose_msg(0.5, 0.25, 0.0))
    assert drv.pose() == pytest.approx((0.5, 0.25, 0.0))
    drv.move_to(3, 1.5, -2.0, np.pi / 2)
    assert drv.pose() == pytest.approx((1.5, -2.0, np.pi / 2))
    goal = next(m for op, t, m in robot.server.received if op == "publish" and t == "/goal_pose")
    assert goal["pose"]["position"] == {"x": 1.5, "y": -2.0, "z": 0.0}
    assert goal["header"]["frame_id"] == "map"
    drv.point(0.3, -0.2)
    cmd = [m for op, t, m in robot.server.received if t == "/pan_tilt/command" and op == "publish"]
    assert cmd[-1]["name"] == ["pan_joint", "tilt_joint"]
    assert cmd[-1]["position"] == [0.3, -0.2]
    frame = drv.capture()
    rgb, mm = robot.sent[-1]
    assert np.array_equal(np.round(np.asarray(frame.rgb) * 255).astype(np.uint8), rgb)
    want = np.where(mm > 0, mm * 0.001, np.nan).astype(np.float32)
    assert np.allclose(np.asarray(frame.depth), want, equal_nan=True, rtol=1e-6)
    assert np.allclose(np.asarray(frame.intrinsics), INTR)
    pos = geometry.camera_position(np.float32([1.5, -2.0]), CAMERA_HEIGHT_M)
    axes = geometry.camera_axes(np.float32(np.pi / 2), np.float32(0.3), np.float32(-0.2))
    assert np.allclose(frame.cam_pos, pos, atol=1e-6)
    assert np.allclose(frame.cam_axes, axes, atol=1e-6)
    drv.timeout_s = 0.5  # no new command: the frame already taken is not taken again
    with pytest.raises(SessionError, match="no colour and depth frames after the command"):
        drv.capture()
    drv.close()


def test_a_silent_robot_and_an_unreachable_bridge_give_clear_errors(fresh_seed):
    quiet = Robot(np.random.default_rng(fresh_seed), answer_goals=False, frames=False)
    try:
        drv = _driver(quiet.server.port, timeout_s=0.5)
        with pytest.raises(
            SessionError, match=r"no pose at position 2 \(1.00, 2.00\) m on /robot_pose"
        ):
            drv.move_to(2, 1.0, 2.0, 0.0)
        drv.point(0.1, 0.0)  # the unit reports its state: the command completes
        with pytest.raises(SessionError, match="within 0.5 s"):
            drv.capture()
        drv.close()
    finally:
        quiet.server.close()
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("localhost", 0))
        port = sock.getsockname()[1]
    with pytest.raises(SessionError, match=f"rosbridge at ws://localhost:{port} not reachable"):
        RosbridgeDriver(CONFIG, port=port, timeout_s=1.0)
    with pytest.raises(SessionError, match="unknown key.*'camera'"):
        RosbridgeDriver(CONFIG, port=port, topics={"camera": "/x"})
    with pytest.raises(SessionError, match="pose_type = 'x'"):
        RosbridgeDriver(CONFIG, port=port, pose_type="x")
