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
from jaxsearch.config import StaticConfig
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
    angles = np.asarray(CONFIG.view_angles())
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
        [*cli, "record-sim", *args, "--out", str(short)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert rec.returncode == 0, rec.stderr
    assert "recorded 2 decisions" in rec.stdout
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
