"""Sessions: the simulator driver records, the real-robot path replays, the decisions agree."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import jax
import numpy as np
import pytest

from jaxsearch import sim
from jaxsearch.calibration import rendered_params
from jaxsearch.config import StaticConfig, view_angles
from jaxsearch.params import canonical_params
from jaxsearch.robot.drivers import record_sim, replay, searcher_for
from jaxsearch.robot.session import SessionError, SessionLog
from jaxsearch.robot.sources import CameraError, RGBDSource, StereoSource
from jaxsearch.robot.stereo import StereoCalibration, middlebury_motorcycle

CONFIG = StaticConfig(max_actions=8)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """(folder, decisions, placement): the session of the first placement of seed 0 in office1
    whose 8 actions include a look and a move (the console test replays both kinds), whatever
    the model's decisions."""
    for placement in range(12):
        folder = tmp_path_factory.mktemp("session") / "sim"
        log, decisions = record_sim("office1", folder, 0, placement, rendered_params(), CONFIG)
        kinds = {d["kind"] for d in SessionLog(folder).decisions()}
        if {"look", "move"} <= kinds:
            return folder, decisions, placement
    raise AssertionError("no placement of seed 0 in office1 looks and moves within 8 actions")


@pytest.fixture(scope="module")
def recorded(session):
    return session[:2]


def test_session_folder_is_complete(recorded):
    folder, decisions = recorded
    log = SessionLog(folder)
    lines = log.decisions()
    assert len(lines) == len(decisions) >= 2
    looks = [d for d in lines if d["kind"] == "look"]
    for d in looks:
        color = cv2.imread(str(folder / "frames" / f"{d['step']:04d}.png"))
        depth = cv2.imread(str(folder / "frames" / f"{d['step']:04d}_depth.png"), -1)
        assert color.shape == (120, 160, 3) and depth.dtype == np.uint16 and depth.max() > 0
    for d in lines:
        b = np.load(folder / "belief" / f"{d['step']:04d}.npz")
        assert b["p"].sum() + b["p_out"] == pytest.approx(1.0, abs=1e-4)
    assert log.meta["scene"] == "office1" and log.meta["start_position"] >= 0


def test_session_decisions_equal_the_simulators(session):
    """The session (frames stored as 8-bit PNG and mm depth, perceived as stored) makes the
    decisions RenderedSearch.trace makes for the same draws: the same functions are used."""
    _, decisions, placement = session
    params = rendered_params()
    search, _ = searcher_for("office1", CONFIG, params)
    draws = sim.draw_ids(
        jax.random.PRNGKey(0),
        search.world,
        CONFIG,
        canonical_params(params),
        np.array([placement], np.int32),
        search.candidates,
    )
    trace = search.trace(jax.tree.map(lambda x: x[0], draws), params)
    angles = np.asarray(view_angles(CONFIG, params))
    simulated = [
        ("move" if s["moved_now"] else "look", int(s["position"]), bool(s["found"])) for s in trace
    ]
    ses = [(d.kind, d.position, d.found) for d in decisions]
    assert ses == simulated
    for d, s in zip(decisions, trace, strict=True):
        if d.kind == "look":
            assert (d.pan, d.tilt) == pytest.approx(tuple(angles[d.view]))
            assert float(s["pan"]) == pytest.approx(d.pan) and float(s["tilt"]) == pytest.approx(
                d.tilt
            )


def test_interrupted_and_corrupt_logs(recorded, tmp_path):
    folder, _ = recorded
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    lines = (copy / "decisions.jsonl").read_text().splitlines()
    (copy / "decisions.jsonl").write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:10])
    assert len(SessionLog(copy).decisions()) == len(lines) - 1  # the torn line is dropped
    report = replay(copy)
    assert report["matching"] == report["steps"] == len(lines) - 1
    # a logged decision that the functions would not make is reported, and only that one
    tampered = [json.loads(x) for x in lines[:-1]]
    tampered[1]["view"] = (tampered[1]["view"] + 1) % 30 if tampered[1]["kind"] == "look" else 0
    (copy / "decisions.jsonl").write_text("".join(json.dumps(d) + "\n" for d in tampered))
    report = replay(copy)
    assert report["matching"] == report["steps"] - 1
    assert [m[0] for m in report["mismatches"]] == [1]
    first_look = next(json.loads(x) for x in lines if json.loads(x)["kind"] == "look")
    (copy / "frames" / f"{first_look['step']:04d}.png").write_bytes(b"not a png")
    intr = SessionLog(copy).meta["intrinsics"]
    with pytest.raises(SessionError, match=f"{first_look['step']:04d}.png"):
        SessionLog(copy).load_frame(first_look["step"], intr, np.zeros(3), np.eye(3))
    with pytest.raises(SessionError, match="already holds a session"):
        SessionLog(copy, {"scene": "x"})
    with pytest.raises(SessionError, match="not a session folder"):
        SessionLog(tmp_path / "nothing").decisions()


def test_cli_record_sim_replay_matches_every_decision(session, tmp_path):
    folder, _, placement = session
    cli = [sys.executable, "-m", "jaxsearch.cli", "robot"]
    short = tmp_path / "short"
    args = ["--scene", "office1", "--steps", "2", "--max-actions", "8"]
    args += ["--placement", str(placement)]
    rec = subprocess.run(
        [*cli, "record-sim", *args, "--out", str(short), "--mcap", str(tmp_path / "short.mcap")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert rec.returncode == 0, rec.stderr
    assert "recorded 2 decisions" in rec.stdout
    from jaxsearch.robot.bag_source import session_from_bag

    meta, logged = session_from_bag(tmp_path / "short.mcap")  # the session, also as MCAP
    assert meta["scene"] == "office1" and logged == SessionLog(short).decisions()
    bad = subprocess.run([*cli, "record-sim", *args, "--out", str(tmp_path / "x"), "--mcap",
                          str(tmp_path / "x.txt")], capture_output=True, text=True)  # fmt: skip
    assert bad.returncode == 2 and "expected a new FILE.mcap" in bad.stderr
    assert not (tmp_path / "x").exists()  # refused before any work
    full = SessionLog(folder).decisions()[:2]
    assert [(d["kind"], d["view"]) for d in SessionLog(short).decisions()] == [
        (d["kind"], d["view"]) for d in full
    ]
    again = subprocess.run(
        [*cli, "record-sim", *args, "--out", str(short)], capture_output=True, text=True
    )
    assert again.returncode == 2 and "already holds a session" in again.stderr
    out = subprocess.run(
        [sys.executable, "-m", "jaxsearch.cli", "robot", "replay", str(folder)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr  # 0 only when every decision matches
    n = len(SessionLog(folder).decisions())
    assert f"{n} of {n} decisions match" in out.stdout
    helped = subprocess.run(
        [sys.executable, "-m", "jaxsearch.cli", "robot", "--help"], capture_output=True, text=True
    )
    assert "record-sim" in helped.stdout and "replay" in helped.stdout


def test_stereo_source_reads_video_files(tmp_path):
    """Real OpenCV capture I/O: the Middlebury pair written as two video files and as one
    side-by-side video; read back, rectified and matched into depth."""
    left, right, _, calib = middlebury_motorcycle()
    left, right = left[:, :740], right[:, :740]  # MJPG wants an even width
    calib = StereoCalibration.from_dict({**calib.to_dict(), "image_size": [740, 500]})
    h, w = left.shape[:2]
    paths = {}
    for name, frames in (("left", [left]), ("right", [right]), ("sbs", [np.hstack([left, right])])):
        path = tmp_path / f"{name}.avi"
        size = frames[0].shape[1::-1]
        vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 5, size)
        assert vw.isOpened()
        for _ in range(2):
            vw.write(cv2.cvtColor(frames[0], cv2.COLOR_RGB2BGR))
        vw.release()
        paths[name] = str(path)
    for source in (
        StereoSource(calib, left=paths["left"], right=paths["right"], max_disparity=64),
        StereoSource(calib, side_by_side=paths["sbs"], max_disparity=64),
    ):
        rgb, depth, intr = source.read()
        assert rgb.shape == (h, w, 3) and depth.shape == (h, w)
        valid = np.isfinite(depth)
        assert valid.mean() > 0.6 and 1.5 < np.median(depth[valid]) < 5.5
        source.read()
        with pytest.raises(CameraError, match="gave no frame"):
            source.read()  # the stream ended: a disconnected camera
        source.close()
    with pytest.raises(CameraError, match="cannot be opened"):
        StereoSource(calib, left=str(tmp_path / "none.avi"), right=paths["right"])
    with pytest.raises(CameraError, match="calibration"):
        StereoSource(calib, side_by_side=paths["left"]).read()  # wrong frame size


def test_rgbd_source(tmp_path):
    rgb = np.zeros((24, 32, 3), np.uint8)
    depth = np.full((24, 32), 1500, np.uint16)
    depth[0, 0] = 0
    cv2.imwrite(str(tmp_path / "0000.png"), rgb)
    cv2.imwrite(str(tmp_path / "0000_depth.png"), depth)
    src = RGBDSource.from_folder(tmp_path, [30.0, 30.0, 16.0, 12.0])
    _, metres, _ = src.read()
    assert np.isnan(metres[0, 0]) and metres[1, 1] == pytest.approx(1.5)
    with pytest.raises(CameraError, match="exhausted"):
        src.read()
    cv2.imwrite(str(tmp_path / "0001.png"), rgb)
    cv2.imwrite(str(tmp_path / "0001_depth.png"), depth.astype(np.uint8))
    src = RGBDSource.from_folder(tmp_path, [30.0, 30.0, 16.0, 12.0])
    src.read()
    with pytest.raises(CameraError, match="16-bit"):
        src.read()
    with pytest.raises(ValueError, match="one depth image per colour image"):
        RGBDSource([tmp_path / "0000.png"], [], [1, 1, 1, 1])


def test_console_run_on_recorded_frames_makes_the_same_decisions(recorded, tmp_path):
    """``jaxsearch robot run``: the console driver (the operator confirms each command on
    stdin) with an RGB-D camera source serving the frames the simulator session stored."""
    folder, decisions = recorded
    meta = SessionLog(folder).meta
    cfg = {
        "scene": "office1",
        "out": str(tmp_path / "console"),
        "start_position": meta["start_position"],
        "max_actions": CONFIG.max_actions,
        "attention": False,
        "camera": {
            "kind": "rgbd",
            "folder": str(folder / "frames"),
            "intrinsics": meta["intrinsics"],
        },
    }
    (tmp_path / "robot.json").write_text(json.dumps(cfg))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxsearch.cli",
            "robot",
            "run",
            "--config",
            str(tmp_path / "robot.json"),
        ],
        input="1.0 2.0 90\nabc\n" + "\n" * 200,  # a measured pose, a typo, then confirmations
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "POINT pan" in out.stdout and "MOVE to position" in out.stdout
    assert "could not read 'abc'" in out.stdout
    console = SessionLog(tmp_path / "console").decisions()
    assert console[0]["pose"] == pytest.approx([1.0, 2.0, np.pi / 2])
    assert console[1]["pose"] == console[0]["pose"]  # no move in between: still the measured one
    sim = SessionLog(folder).decisions()
    first_move = next(i for i, d in enumerate(console) if d["kind"] == "move")
    for mine, theirs in zip(console[first_move:], sim[first_move:], strict=True):
        assert mine["pose"] == pytest.approx(theirs["pose"])  # confirmed: the commanded pose
    assert [(d["kind"], d["position"], d["view"], d["found"]) for d in console] == [
        (d.kind, d.position, d.view, d.found) for d in decisions
    ]


def test_an_unknown_boundary_session_scans_maps_and_replays_to_every_decision(tmp_path):
    """With unknown boundaries a session starts with its primary scan, maps each frame's
    depth, and its replay from the stored frames (millimetre depth) makes every decision
    again."""
    config = StaticConfig(max_actions=6, boundaries="unknown", primary_scan_looks=3)
    folder = tmp_path / "unknown"
    log, decisions = record_sim("office1", folder, 0, 0, rendered_params(), config)
    _, searcher = searcher_for("office1", config, rendered_params())
    start = int(log.meta["start_position"])
    scan = [int(v) for v in np.asarray(searcher.world.mapping.scan_views[start]) if v >= 0]
    logged = SessionLog(folder).decisions()
    assert log.meta["config"]["boundaries"] == "unknown"
    first = logged[: len(scan)]
    assert [(d["kind"], d["view"]) for d in first] == [("look", v) for v in scan[: len(first)]]
    out = replay(folder)
    assert out["mismatches"] == [] and out["matching"] == len(logged) == len(decisions)


def _mcap_messages(path):
    """{topic: [(schema name, decoded message)]} read with the ``mcap`` library (not rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((schema.name, msg))
    return out


def test_a_session_exported_as_a_ros2_bag_opens_in_mcap_tools_and_replays_to_every_decision(
    recorded, tmp_path
):
    """``jaxsearch robot export`` writes the session as a ROS 2 bag (MCAP storage) of standard
    messages; the ``mcap`` library reads its MCAP file (counts, types, one belief against the
    session's own .npz), and the session replayed from the bag, frames through the bag camera
    source and posed by its tf, makes exactly the same decisions."""
    folder, decisions = recorded
    bag = tmp_path / "session"
    cli = [sys.executable, "-m", "jaxsearch.cli", "robot"]
    out = subprocess.run([*cli, "export", str(folder), "--out", str(bag)], capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "(ros2)" in out.stdout and (bag / "metadata.yaml").is_file()
    logged = SessionLog(folder).decisions()
    looks = [d for d in logged if d["kind"] == "look"]
    msgs = _mcap_messages(next(bag.glob("*.mcap")))
    counts = {topic: len(v) for topic, v in msgs.items()}
    assert counts == {
        "/jaxsearch/session": 1,
        "/tf": len(logged),
        "/camera/color/camera_info": len(looks),
        "/camera/color/image_raw": len(looks),
        "/camera/depth/image_raw": len(looks),
        "/robot/pose": len(logged),
        "/jaxsearch/decision": len(logged),
        "/jaxsearch/belief": len(logged),
    }
    types = {topic: {name for name, _ in v} for topic, v in msgs.items()}
    assert types["/jaxsearch/belief"] == {"sensor_msgs/msg/PointCloud2"}
    assert types["/camera/depth/image_raw"] == {"sensor_msgs/msg/Image"}
    assert types["/tf"] == {"tf2_msgs/msg/TFMessage"}
    step = len(logged) // 2
    cloud = msgs["/jaxsearch/belief"][step][1]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "p"] and cloud.point_step == 16
    points = np.frombuffer(bytes(cloud.data), "<f4").reshape(-1, 4)
    belief = np.load(folder / "belief" / f"{step:04d}.npz")
    assert np.array_equal(points[:, 3], belief["p"])
    assert np.array_equal(points[:, :3], np.load(folder / "belief" / "voxels.npz")["centres"])
    depth = msgs["/camera/depth/image_raw"][0][1]
    stored = cv2.imread(str(folder / "frames" / f"{looks[0]['step']:04d}_depth.png"), -1)
    assert depth.encoding == "16UC1"
    assert np.array_equal(np.frombuffer(bytes(depth.data), "<u2").reshape(stored.shape), stored)
    assert json.loads(msgs["/jaxsearch/decision"][-1][1].data)["step"] == logged[-1]["step"]

    report = replay(bag)
    assert report["mismatches"] == [] and report["matching"] == len(logged) == len(decisions)
    again = subprocess.run([*cli, "export", str(folder), "--out", str(bag)], capture_output=True,
                           text=True)  # fmt: skip
    assert again.returncode == 2 and "exists; choose a new bag name" in again.stderr


@pytest.mark.slow
@pytest.mark.parametrize("fmt, name", [("mcap", "session.mcap"), ("ros1", "session.bag")])
def test_a_session_exported_as_mcap_or_a_ros1_bag_replays_to_every_decision(
    recorded, tmp_path, fmt, name
):
    from jaxsearch.robot.bag_write import export_session

    folder, decisions = recorded
    bag = export_session(folder, tmp_path / name, fmt)
    for recorded_pose in (True, False):
        report = replay(bag, use_recorded_pose=recorded_pose)
        assert report["mismatches"] == [] and report["matching"] == len(decisions)


def test_a_rosbridge_session_from_robot_json_makes_the_same_decisions(recorded, tmp_path):
    """``jaxsearch robot run`` with the rosbridge driver (robot.json) against a
    rosbridge-protocol server written for the test, playing a robot whose camera gives the
    simulator session's stored frames: every decision is the simulator's."""
    from rosbridge_fake import FakeRosbridge, camera_info_msg, image_msg, pose_msg

    folder, decisions = recorded
    log = SessionLog(folder)
    meta = log.meta
    looks = iter([d["step"] for d in log.decisions() if d["kind"] == "look"])
    _, searcher = searcher_for("office1", CONFIG, rendered_params())
    world = searcher.world
    start = meta["start_position"]
    first = next(d["step"] for d in log.decisions() if d["kind"] == "look")
    h, w = log.frame_pixels(first)[0].shape[:2]

    def robot(topic, msg):
        if topic == "/goal_pose":
            p, q = msg["pose"]["position"], msg["pose"]["orientation"]
            server.publish("/robot_pose", pose_msg(p["x"], p["y"], 2 * np.arctan2(q["z"], q["w"])))
        elif topic == "/pan_tilt/command":
            rgb, mm = log.frame_pixels(next(looks))
            color = image_msg(rgb, "rgb8")
            server.publish("/camera/color/image_raw", color)
            server.publish(
                "/camera/depth/image_raw", image_msg(mm, "16UC1") | {"header": color["header"]}
            )

    server = FakeRosbridge(robot)
    cfg = {
        "scene": "office1",
        "out": str(tmp_path / "bridge"),
        "start_position": start,
        "max_actions": CONFIG.max_actions,
        "attention": False,
        "driver": {"kind": "rosbridge", "port": server.port, "timeout_s": 120},
    }
    (tmp_path / "robot.json").write_text(json.dumps(cfg))
    cli = [sys.executable, "-m", "jaxsearch.cli", "robot", "run", "--config"]
    proc = subprocess.Popen([*cli, str(tmp_path / "robot.json")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        server.wait_subscribed("/camera/color/camera_info", timeout_s=300)
        server.wait_subscribed("/robot_pose")
        xy = np.asarray(world.positions[start], np.float64)
        server.publish("/robot_pose", pose_msg(*xy, float(world.position_yaw[start])))
        server.publish("/camera/color/camera_info", camera_info_msg(meta["intrinsics"], w, h))
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        proc.kill()
        server.close()
    assert proc.returncode == 0, stderr[-2000:]
    bridge = SessionLog(tmp_path / "bridge").decisions()
    assert [(d["kind"], d["position"], d["view"], d["found"]) for d in bridge] == [
        (d.kind, d.position, d.view, d.found) for d in decisions
    ]
    goals = [m for op, t, m in server.received if op == "publish" and t == "/goal_pose"]
    assert len(goals) == sum(d.kind == "move" for d in decisions) >= 1


@pytest.mark.slow
def test_a_bag_replay_from_robot_json_makes_the_same_decisions(recorded, tmp_path):
    """``jaxsearch robot run`` with the replay driver and a bag camera (docs/robot.md's third
    robot.json) over the session exported as MCAP: the simulator session's decisions."""
    from jaxsearch.robot.bag_write import export_session

    folder, decisions = recorded
    bag = export_session(folder, tmp_path / "s.mcap")
    cfg = {
        "scene": "office1",
        "out": str(tmp_path / "again"),
        "start_position": SessionLog(folder).meta["start_position"],
        "max_actions": CONFIG.max_actions,
        "attention": False,
        "driver": {"kind": "replay", "recorded_pose": True},
        "camera": {"kind": "bag", "path": str(bag), "color_topic": "/camera/color/image_raw",
                   "depth_topic": "/camera/depth/image_raw",
                   "info_topic": "/camera/color/camera_info", "camera_frame": "camera_optical"},
    }  # fmt: skip
    (tmp_path / "robot.json").write_text(json.dumps(cfg))
    cli = [sys.executable, "-m", "jaxsearch.cli", "robot", "run", "--config"]
    out = subprocess.run([*cli, str(tmp_path / "robot.json")], capture_output=True, text=True,
                         timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    again = SessionLog(tmp_path / "again").decisions()
    assert [(d["kind"], d["position"], d["view"], d["found"]) for d in again] == [
        (d.kind, d.position, d.view, d.found) for d in decisions
    ]


def test_a_session_recorded_for_the_3d_viewer_holds_its_frames_and_beliefs(recorded, tmp_path):
    from test_view3d import column, read_rrd

    from jaxsearch.view3d import record_session, shown_voxels

    folder, _ = recorded
    log = SessionLog(folder)
    lines = log.decisions()
    looks = [d for d in lines if d["kind"] == "look"]
    ents = read_rrd(record_session(folder, tmp_path / "session.rrd", share=0.1))
    images = column(ents["/world/camera/image"], "Image:buffer")
    assert len(images) == len(looks)
    rgb, _ = log.frame_pixels(looks[-1]["step"])
    assert np.array_equal(np.asarray(images[-1], np.uint8).reshape(rgb.shape), rgb)
    belief = column(ents["/world/belief"], "Points3D:positions")
    centres = log.voxels()
    last = np.load(folder / "belief" / f"{lines[-1]['step']:04d}.npz")["p"]
    assert len(belief) == len(lines)
    assert np.allclose(np.asarray(belief[-1]), centres[shown_voxels(last, 0.1)])
    cams = column(ents["/world/camera"], "Transform3D:translation")
    assert np.allclose(np.reshape(cams, (-1, 3)), [d["camera_pos"] for d in looks])
