"""ROS bags and MCAP files: messages to arrays, the bag camera source, tf, and the extras."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxsearch.errors import CameraError, ExtraError, SessionError, require_extra
from jaxsearch.robot import ros_msgs
from jaxsearch.robot.bag_source import BagSource, TfTree, is_bag, session_from_bag
from jaxsearch.robot.bag_write import FORMATS, BagWriter, yaw_quaternion

INTR = np.array([30.0, 31.0, 16.0, 12.5])  # jaxsearch's convention (pixel centres at + 0.5)


def _bag_name(tmp_path, fmt: str):
    return tmp_path / {"mcap": "b.mcap", "ros1": "b.bag"}.get(fmt, "b")


def _image(rng, h=24, w=32):
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    mm = rng.integers(0, 6000, (h, w), dtype=np.uint16)
    mm[0, :3] = 0  # unknown depth
    return rgb, mm


def test_quaternions_equal_scipys_on_random_rotations(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    mats = Rotation.random(200, random_state=fresh_seed).as_matrix()
    # near half turns (trace <= 0) take the other branches of the conversion
    axes = rng.normal(size=(60, 3))
    half = Rotation.from_rotvec(axes / np.linalg.norm(axes, axis=1, keepdims=True) * np.pi)
    for r in np.concatenate([mats, half.as_matrix()]):
        q = ros_msgs.quat_from_matrix(r)
        ref = Rotation.from_matrix(r).as_quat()  # (x, y, z, w)
        ref = -ref if ref[3] < 0 else ref
        if abs(q[3]) < 1e-9:  # w = 0: q and -q are the same rotation
            ref = ref if np.dot(ref, q) > 0 else -ref
        assert np.allclose(q, ref, atol=1e-12)
        assert np.allclose(ros_msgs.matrix_from_quat(q), r, atol=1e-12)


def test_the_optical_frame_convention_by_hand():
    """A camera looking along world +x, up +z: jaxsearch's rows (right, up, forward) are
    (0, -1, 0), (0, 0, 1), (1, 0, 0); ROS's optical frame (x right, y down, z forward) has the
    quaternion (-0.5, 0.5, -0.5, 0.5) there (the usual camera_link -> optical rotation)."""
    axes = np.array([[0.0, -1, 0], [0, 0, 1], [1, 0, 0]])
    q = ros_msgs.quat_from_matrix(ros_msgs.optical_rotation(axes))
    assert np.allclose(q, [-0.5, 0.5, -0.5, 0.5])
    back = ros_msgs.cam_axes_from_rotation(ros_msgs.matrix_from_quat(q))
    assert np.allclose(back, axes)


def _msg(data: np.ndarray, encoding: str, step=None, big=False):
    h, w = data.shape[:2]
    raw = data.astype(data.dtype.newbyteorder(">" if big else "<")).tobytes()
    row = len(raw) // h
    step = step or row
    padded = b"".join(raw[i * row : (i + 1) * row] + b"\x07" * (step - row) for i in range(h))
    return SimpleNamespace(
        height=h, width=w, step=step, encoding=encoding, is_bigendian=int(big),
        data=np.frombuffer(padded, np.uint8),
    )  # fmt: skip


def test_every_encoding_decodes_to_the_pixels_or_is_refused_by_name(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    rgb, mm = _image(rng)
    rgba = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 9, np.uint8)], axis=2)
    cases = {
        "rgb8": rgb,
        "bgr8": rgb[..., ::-1],
        "rgba8": rgba,
        "bgra8": np.concatenate([rgb[..., ::-1], rgba[..., 3:]], axis=2),
    }
    for enc, px in cases.items():
        for step in (None, px.shape[1] * px.shape[2] + 5):  # rows padded past the pixels
            assert np.array_equal(ros_msgs.color_image(_msg(px, enc, step)), rgb), enc
    gray = ros_msgs.color_image(_msg(rgb[..., :1], "mono8"))
    assert np.array_equal(gray, np.repeat(rgb[..., :1], 3, axis=2))
    metres = np.where(mm > 0, mm.astype(np.float64) * 0.001, np.nan).astype(np.float32)
    for big in (False, True):
        for enc in ("16UC1", "mono16"):
            got = ros_msgs.depth_image(_msg(mm, enc, big=big))
            assert np.array_equal(got, metres, equal_nan=True), (enc, big)
        f32 = ros_msgs.depth_image(_msg(np.nan_to_num(metres, nan=0.0), "32FC1", big=big))
        assert np.array_equal(f32, metres, equal_nan=True)
    for bad in ("yuv422", "bayer_rggb8", "8UC3", "32FC1"):
        with pytest.raises(CameraError, match=f"colour encoding '{bad}'.*allowed rgb8"):
            ros_msgs.color_image(_msg(rgb, bad))
    with pytest.raises(CameraError, match="depth encoding 'rgb8'"):
        ros_msgs.depth_image(_msg(rgb, "rgb8"))
    with pytest.raises(CameraError, match="step 10 holds"):
        ros_msgs.color_image(_msg(rgb, "rgb8", step=10))


def test_compressed_images_and_compressed_depth(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    rgb, mm = _image(rng)
    png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1]
    msg = SimpleNamespace(format="png", data=png)
    assert np.array_equal(ros_msgs.color_image(msg), rgb)
    jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1]
    want = cv2.cvtColor(cv2.imdecode(jpg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(ros_msgs.color_image(SimpleNamespace(format="jpeg", data=jpg)), want)
    header = np.zeros(12, np.uint8)  # image_transport's ConfigHeader, unused for 16UC1
    data = np.concatenate([header, cv2.imencode(".png", mm)[1]])
    msg = SimpleNamespace(format="16UC1; compressedDepth png", data=data)
    metres = np.where(mm > 0, mm * 0.001, np.nan).astype(np.float32)
    assert np.array_equal(ros_msgs.depth_image(msg), metres, equal_nan=True)
    # 32FC1: quantized inverse depth, depth = a / (v - b)
    a, b = 1.5, -0.25
    v = np.clip(np.round(a / np.nan_to_num(metres, nan=np.inf) + b), 0, 65535).astype(np.uint16)
    v[mm == 0] = 0
    head = np.concatenate([np.zeros(4, np.uint8), np.frombuffer(np.float32([a, b]), np.uint8)])
    msg = SimpleNamespace(
        format="32FC1; compressedDepth png",
        data=np.concatenate([head, cv2.imencode(".png", v)[1]]),
    )
    got = ros_msgs.depth_image(msg)
    want = np.where(v > 0, a / (v.astype(np.float64) - b), np.nan).astype(np.float32)
    assert np.array_equal(got, want, equal_nan=True)
    with pytest.raises(CameraError, match="not a colour jpeg/png"):
        ros_msgs.color_image(msg)
    with pytest.raises(CameraError, match="compressed depth 'png'"):
        ros_msgs.depth_image(SimpleNamespace(format="png", data=png))


def _write_frames(bag, frames, fmt_color="rgb8", info=True, tf=True):
    """Frames (rgb, mm, stamp_ns, cam_pos, cam_axes) with their camera info and tf."""
    for rgb, mm, t, pos, axes in frames:
        if tf:
            q = ros_msgs.quat_from_matrix(ros_msgs.optical_rotation(axes))
            bag.write_tf(t, [("map", "camera_optical", pos, q)])
        if info:
            bag.write_camera_info("/cam/info", t, INTR, rgb.shape[1], rgb.shape[0])
        if fmt_color == "png":
            png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
            bag.write_compressed("/cam/color", t, png, "png")
        else:
            bag.write_image(
                "/cam/color", t, rgb if fmt_color == "rgb8" else rgb[..., ::-1], fmt_color
            )
        bag.write_image("/cam/depth", t + 1000, mm, "16UC1")  # 1 us apart: within sync_s


@pytest.mark.parametrize("fmt", FORMATS)
def test_bag_source_reads_back_what_was_written_in_every_container(tmp_path, fresh_seed, fmt):
    rng = np.random.default_rng(fresh_seed)
    frames = []
    for i in range(3):
        rgb, mm = _image(rng)
        r = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
        axes = ros_msgs.cam_axes_from_rotation(r)  # rows right, up, forward: left-handed
        frames.append((rgb, mm, (i + 1) * 10**9, rng.normal(size=3), axes))
    path = _bag_name(tmp_path, fmt)
    with BagWriter(path, fmt) as bag:
        _write_frames(bag, frames, fmt_color="png" if fmt == "ros1" else "bgr8")
    assert path.exists() and is_bag(path) and not path.with_name(path.name + ".partial").exists()
    src = BagSource(path, "/cam/color", "/cam/depth", info_topic="/cam/info",
                    camera_frame="camera_optical")  # fmt: skip
    for rgb, mm, _, pos, axes in frames:
        got_rgb, depth, intr, (got_pos, got_axes) = src.read_posed()
        assert np.array_equal(got_rgb, rgb)
        want = np.where(mm > 0, mm.astype(np.float64) * 0.001, np.nan).astype(np.float32)
        assert np.array_equal(depth, want, equal_nan=True)
        assert np.array_equal(intr, INTR.astype(np.float32))
        assert np.allclose(got_pos, pos, atol=1e-12) and np.allclose(got_axes, axes, atol=1e-12)
    with pytest.raises(CameraError, match="exhausted after 3 frames"):
        src.read()
    src.close()


def test_bag_source_pairs_by_stamp_and_names_what_is_missing(tmp_path, fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    (rgb, mm), (rgb2, mm2) = _image(rng), _image(rng)
    path = tmp_path / "pairs.mcap"
    with BagWriter(path) as bag:
        bag.write_image("/cam/color", 10**9, rgb, "rgb8")  # its depth is 0.5 s later: dropped
        bag.write_image("/cam/depth", 15 * 10**8, mm, "16UC1")
        bag.write_image("/cam/color", 2 * 10**9, rgb2, "rgb8")
        bag.write_image("/cam/depth", 2 * 10**9 + 10**7, mm2, "16UC1")
        bag.write_image("/cam/small", 3 * 10**9, rgb[:12], "rgb8")
    src = BagSource(path, "/cam/color", "/cam/depth", intrinsics=INTR)
    got, _, intr = src.read()
    assert np.array_equal(got, rgb2) and src.dropped == 2 and np.allclose(intr, INTR)
    with pytest.raises(CameraError, match="exhausted after 1 frames"):
        src.read()
    with pytest.raises(CameraError, match="has no topic '/nope'; it has /cam/color"):
        BagSource(path, "/nope", "/cam/depth", intrinsics=INTR)
    with pytest.raises(CameraError, match="either info_topic or intrinsics"):
        BagSource(path, "/cam/color", "/cam/depth")
    with pytest.raises(CameraError, match="registered to colour"):
        BagSource(path, "/cam/small", "/cam/depth", intrinsics=INTR, sync_s=2.0).read()
    with pytest.raises(CameraError, match="does not exist"):
        BagSource(tmp_path / "none.mcap", "/cam/color", "/cam/depth", intrinsics=INTR)
    (tmp_path / "junk.mcap").write_bytes(b"not a bag")
    with pytest.raises(CameraError, match="cannot be read"):
        BagSource(tmp_path / "junk.mcap", "/cam/color", "/cam/depth", intrinsics=INTR)
    with pytest.raises(SessionError, match="not an exported session"):
        session_from_bag(path)


def test_camera_info_must_come_first_and_fit_the_images(tmp_path, fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    rgb, mm = _image(rng)
    path = tmp_path / "info.mcap"
    with BagWriter(path) as bag:
        bag.write_image("/cam/color", 10**9, rgb, "rgb8")
        bag.write_image("/cam/depth", 10**9, mm, "16UC1")
        bag.write_camera_info("/cam/info", 2 * 10**9, INTR, 64, 48)
        bag.write_image("/cam/color", 3 * 10**9, rgb, "rgb8")
        bag.write_image("/cam/depth", 3 * 10**9, mm, "16UC1")
    src = BagSource(path, "/cam/color", "/cam/depth", info_topic="/cam/info")
    with pytest.raises(CameraError, match="no CameraInfo at or before"):
        src.read()
    with pytest.raises(CameraError, match="is for 64 x 48 px but the images are 32 x 24"):
        src.read()


def test_the_pose_comes_from_a_tf_chain_with_odometry(tmp_path, fresh_seed):
    """map <- base_link from nav_msgs/Odometry, base_link <- camera_optical static: the
    camera's pose is their composition, the latest odometry at or before each frame."""
    rng = np.random.default_rng(fresh_seed)
    rgb, mm = _image(rng)
    mount = np.eye(4)
    mount[:3, :3] = ros_msgs.optical_rotation([[0, -1, 0], [0, 0, 1], [1, 0, 0]])
    mount[:3, 3] = [0.1, 0.0, 1.2]
    path = tmp_path / "tf.mcap"
    poses = [(rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)) for _ in range(2)]
    with BagWriter(path) as bag:
        q = ros_msgs.quat_from_matrix(mount[:3, :3])
        bag.write_tf(0, [("base_link", "camera_optical", mount[:3, 3], q)], topic="/tf_static")
        for i, (xy, yaw) in enumerate(poses):
            t = (i + 1) * 10**9
            bag.write_odometry("/odom", t, [*xy, 0.0], yaw_quaternion(yaw), "map", "base_link")
            bag.write_image("/cam/color", t + 5, rgb, "rgb8")
            bag.write_image("/cam/depth", t + 5, mm, "16UC1")
        bag.write_odometry(
            "/odom", 9 * 10**9, [50.0, 0, 0], yaw_quaternion(0.0), "map", "base_link"
        )
    src = BagSource(path, "/cam/color", "/cam/depth", intrinsics=INTR, pose_topic="/odom",
                    camera_frame="camera_optical")  # fmt: skip
    for xy, yaw in poses:
        base = np.eye(4)
        base[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
        base[:3, 3] = [*xy, 0.0]
        want = base @ mount
        _, _, _, (pos, axes) = src.read_posed()
        assert np.allclose(pos, want[:3, 3], atol=1e-9)
        assert np.allclose(axes, ros_msgs.cam_axes_from_rotation(want[:3, :3]), atol=1e-9)
    src = BagSource(path, "/cam/color", "/cam/depth", intrinsics=INTR, pose_topic="/odom",
                    camera_frame="camera_optical", world_frame="earth")  # fmt: skip
    with pytest.raises(CameraError, match="no chain from 'earth' to 'camera_optical'"):
        src.read_posed()


def test_tf_tree_refuses_two_parents_and_times_before_the_first():
    tree = TfTree()
    tree.add("map", "a", 10, np.eye(4))
    with pytest.raises(CameraError, match="two parents"):
        tree.add("odom", "a", 11, np.eye(4))
    with pytest.raises(CameraError, match="at or before"):
        tree.lookup("map", "a", 5)
    shift = np.eye(4)
    shift[0, 3] = 2.0
    tree.add("map", "a", 20, shift)
    assert tree.lookup("map", "a", 19)[0, 3] == 0.0 and tree.lookup("/map", "/a", 20)[0, 3] == 2.0


def test_a_missing_extra_names_the_extra_and_no_extra_loads_with_the_core():
    with pytest.raises(ExtraError, match=r"pip install 'jaxsearch\[ros\]'"):
        require_extra("rosbags_that_is_not_there.highlevel", "ros")
    script = (
        "import sys\n"
        "import jaxsearch, jaxsearch.cli.run, jaxsearch.robot.cli, jaxsearch.robot.drivers\n"
        "import jaxsearch.robot.bag_source, jaxsearch.robot.bag_write, jaxsearch.robot.ros_msgs\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'rosbags', 'mcap', 'mcap_ros2', 'roslibpy', 'rerun', 'websockets', 'twisted'}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr


def test_robot_json_takes_the_bag_camera_and_the_new_drivers(tmp_path, fresh_seed):
    from jaxsearch.errors import ConfigError
    from jaxsearch.robot.cli import _camera, check_robot_config

    rng = np.random.default_rng(fresh_seed)
    rgb, mm = _image(rng)
    path = tmp_path / "cam.mcap"
    with BagWriter(path) as bag:
        axes = ros_msgs.cam_axes_from_rotation(np.eye(3))
        _write_frames(bag, [(rgb, mm, 10**9, np.zeros(3), axes)])
    camera = {"kind": "bag", "path": str(path), "color_topic": "/cam/color",
              "depth_topic": "/cam/depth", "info_topic": "/cam/info"}  # fmt: skip
    base = {"scene": "office1", "camera": camera}
    for driver in ({"kind": "console"}, {"kind": "replay", "recorded_pose": False}):
        assert check_robot_config({**base, "driver": driver})
    got, depth, intr = _camera(camera).read()
    assert np.array_equal(got, rgb) and np.allclose(intr, INTR)
    bridge = {"kind": "rosbridge", "host": "robot", "port": 9090, "topics": {"goal": "/g"}}
    assert check_robot_config({"scene": "office1", "driver": bridge})
    bad = [
        ({**base, "driver": {"kind": "telepathy"}}, "driver.kind = 'telepathy'; allowed 'console'"),
        ({**base, "driver": {"kind": "replay", "speed": 1}}, "driver.speed: unknown key"),
        ({**base, "driver": bridge}, "rosbridge driver takes its frames from the bridge"),
        ({"scene": "office1", "driver": {**bridge, "port": "9090"}}, "driver.port: expected int"),
        ({**base, "camera": {**camera, "intrinsics": [1, 1, 1, 1]}}, "one of info_topic or"),
        ({**base, "camera": {"kind": "bag", "path": "x.mcap"}}, "camera.color_topic: missing"),
        ({**base, "camera": {**camera, "topic": "/x"}}, "camera.topic: unknown key"),
    ]
    for cfg, message in bad:
        with pytest.raises(ConfigError, match=message):
            check_robot_config(cfg)


def test_the_documented_robot_json_files_are_valid():
    """docs/robot.md's three complete robot.json files pass the config check."""
    import json
    import re
    from pathlib import Path

    from jaxsearch.robot.cli import check_robot_config

    text = (Path(__file__).parents[1] / "docs" / "robot.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", text, re.S)
    kinds = [check_robot_config(json.loads(b))["driver"]["kind"] for b in blocks]
    assert kinds == ["console", "rosbridge", "replay"]


@pytest.mark.parametrize(
    "hidden, argv, extra",
    [("rosbags", ["robot", "export", "{folder}", "--out", "{folder}/x.mcap"], "ros"),
     ("rerun", ["view", "--session", "{folder}", "--out", "{folder}/x.rrd"], "viz")],
)  # fmt: skip
def test_a_command_without_its_extra_says_in_one_line_which_to_install(
    tmp_path, hidden, argv, extra
):
    """With the extra's package unimportable, the command exits 2 with one line naming the
    extra (no traceback)."""
    from jaxsearch.robot.session import Decision, SessionLog

    log = SessionLog(tmp_path, {"scene": "office1"})
    log.append(Decision(0, "look", 0, 0, 0.0, 0.0, False, 1, 1.0))
    args = [a.format(folder=tmp_path) for a in argv]
    script = (
        "import sys\n"
        f"sys.modules[{hidden!r}] = None\n"
        "from jaxsearch.cli import main\n"
        f"sys.exit(main({args!r}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'jaxsearch[{extra}]'" in lines[0], out.stderr
