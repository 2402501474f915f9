"""``jaxsearch robot ...``: run a session on a robot, record one in the simulator, replay one.

    jaxsearch robot run --config robot.json
    jaxsearch robot record-sim --scene office1 --steps 20 --out sessions/sim1
    jaxsearch robot replay sessions/sim1
    jaxsearch robot export sessions/sim1 --out sim1.mcap     # needs jaxsearch[ros]
    jaxsearch robot replay sim1.mcap                          # from the bag's frames and tf

``robot.json`` for ``run`` (docs/robot.md has a complete file for each driver)::

    {
      "scene": "office1",                      # built-in scene or MJCF path, or instead:
      "room": {"size_m": [5, 4, 2.5], "obstacles": [{"lo": [0, 0, 0], "hi": [1, 0.6, 0.75]}]},
      "out": "sessions/run1",                  # a new folder
      "start_position": 0,
      "max_actions": 60,
      "attention": true,
      "mcap": "sessions/run1.mcap",            # optional: the session also as MCAP at its end
      "driver": {"kind": "console"}            # the default: an operator executes commands
             or {"kind": "rosbridge", "host": "robot.local", "port": 9090,
                 "topics": {"goal": "/goal_pose", "pose": "/amcl_pose_stamped", ...},
                 "pose_type": "geometry_msgs/PoseStamped", "timeout_s": 30}
             or {"kind": "replay", "recorded_pose": true},  # frames from the camera (a bag)
      "camera": {"kind": "stereo", "calibration": "stereo.yaml", "left": 0, "right": 1}
             or {"kind": "stereo", "calibration": "stereo.json", "side_by_side": 0}
             or {"kind": "rgbd", "folder": "frames/", "intrinsics": [fx, fy, cx, cy],
                 "depth_scale_m": 0.001}
             or {"kind": "bag", "path": "run.mcap", "color_topic": "/camera/color/image_raw",
                 "depth_topic": "/camera/depth/image_raw",
                 "info_topic": "/camera/color/camera_info", "camera_frame": "camera_optical"}
    }

With the rosbridge driver the frames come over the bridge: no "camera".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from jaxsearch.errors import ConfigError


def _print_decision(d) -> None:
    what = f"look view {d.view:2d}" if d.kind == "look" else "move      "
    print(f"step {d.step:3d}: {what} at position {d.position:2d}, found={d.found}", flush=True)


def _params(attention: bool):
    from jaxsearch.calibration import rendered_params
    from jaxsearch.config import AttentionParams

    return rendered_params(attention=AttentionParams(enabled=attention))


def cmd_record_sim(a: argparse.Namespace) -> int:
    from jaxsearch.robot.drivers import record_sim

    if a.steps is not None and a.steps < 1:
        raise ConfigError(f"--steps = {a.steps} must be >= 1")
    from jaxsearch.config import StaticConfig

    config = StaticConfig(max_actions=a.max_actions)
    _check_mcap(a.mcap)
    log, decisions = record_sim(
        a.scene,
        a.out,
        a.seed,
        a.placement,
        _params(a.attention),
        config,
        a.steps,
        _print_decision,
    )
    found = any(d.found for d in decisions)
    print(f"recorded {len(decisions)} decisions in {log.folder} (found: {found})")
    _export_mcap(log.folder, a.mcap)
    return 0


def _check_mcap(path: str | None) -> None:
    """Before any work: the extra is there and the MCAP file is new, in an existing folder."""
    if path is None:
        return
    from jaxsearch.errors import require_extra

    require_extra("rosbags.rosbag2", "ros")
    out = Path(path)
    if out.suffix != ".mcap" or out.exists() or not out.parent.is_dir():
        raise ConfigError(f"mcap {path}: expected a new FILE.mcap in an existing folder")


def _export_mcap(folder, path: str | None) -> None:
    if path is not None:
        from jaxsearch.robot.bag_write import export_session

        print(f"wrote {export_session(folder, path, 'mcap')}")


def cmd_export(a: argparse.Namespace) -> int:
    from jaxsearch.robot.bag_write import export_session

    fmt = a.format or {".mcap": "mcap", ".bag": "ros1"}.get(Path(a.out).suffix, "ros2")
    out = export_session(a.folder, a.out, fmt, belief=not a.no_belief)
    print(f"exported {a.folder} to {out} ({fmt})")
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    from jaxsearch.robot.drivers import replay

    report = replay(a.folder, use_recorded_pose=not a.commanded_pose)
    for step, logged, replayed in report["mismatches"]:
        print(f"step {step}: logged {logged}, replayed {replayed}")
    print(f"{report['matching']} of {report['steps']} decisions match")
    if report["torn_line"] is not None:
        print(
            "the log's last line was torn by an interruption and is not replayed: "
            f"{report['torn_line'][:120]!r}; the session is incomplete"
        )
        return 1
    return 0 if report["matching"] == report["steps"] else 1


_NUMBER = (int, float)
_TOP = {
    "scene": str,
    "room": dict,
    "out": str,
    "start_position": int,
    "max_actions": int,
    "attention": bool,
    "mcap": str,
    "driver": dict,
    "camera": dict,
}
_CAMERA = {
    "stereo": {
        "kind": str,
        "calibration": str,
        "left": (int, type(None)),
        "right": (int, type(None)),
        "side_by_side": (int, type(None)),
        "max_disparity": int,
    },
    "rgbd": {"kind": str, "folder": str, "intrinsics": list, "depth_scale_m": _NUMBER},
    "bag": {
        "kind": str,
        "path": str,
        "color_topic": str,
        "depth_topic": str,
        "info_topic": str,
        "intrinsics": list,
        "pose_topic": str,
        "world_frame": str,
        "camera_frame": str,
        "pose_child_frame": str,
        "depth_scale_m": _NUMBER,
        "sync_s": _NUMBER,
    },
}
_DRIVER = {
    "console": {"kind": str},
    "replay": {"kind": str, "recorded_pose": bool},
    "rosbridge": {
        "kind": str,
        "host": str,
        "port": int,
        "topics": dict,
        "pose_type": str,
        "world_frame": str,
        "timeout_s": _NUMBER,
        "position_tolerance_m": _NUMBER,
        "angle_tolerance_rad": _NUMBER,
        "sync_s": _NUMBER,
        "depth_scale_m": _NUMBER,
    },
}


def _check_fields(where: str, values: dict, schema: dict) -> None:
    """ConfigError naming the key for an unknown key or a value of the wrong type (a bool is
    not an int here, nor a string a bool)."""
    if not isinstance(values, dict):
        raise ConfigError(f"robot config {where}: expected an object, got {values!r}")
    for key, value in values.items():
        if key not in schema:
            allowed = ", ".join(sorted(schema))
            raise ConfigError(f"robot config {where}{key}: unknown key; allowed {allowed}")
        want = schema[key]
        wrong = not isinstance(value, want) or (want is not bool and isinstance(value, bool))
        if wrong:
            name = " or ".join(t.__name__ for t in (want if isinstance(want, tuple) else (want,)))
            raise ConfigError(f"robot config {where}{key}: expected {name}, got {value!r}")


def _names(schema: dict) -> str:
    return ", ".join(repr(k) for k in schema)


def check_robot_config(cfg) -> dict:
    """``robot.json``'s values checked against its schema (the module docstring): unknown keys,
    types and ranges named in a ConfigError; returns ``cfg``."""
    _check_fields("", cfg, _TOP)
    if ("scene" in cfg) == ("room" in cfg):
        raise ConfigError("robot config needs one of 'scene' (name or MJCF path) or 'room'")
    for key, lo in (("start_position", 0), ("max_actions", 1)):
        if key in cfg and cfg[key] < lo:
            raise ConfigError(f"robot config {key} = {cfg[key]}; allowed an int >= {lo}")
    driver = cfg.get("driver", {"kind": "console"})
    if not isinstance(driver, dict) or driver.get("kind") not in _DRIVER:
        kind = driver.get("kind") if isinstance(driver, dict) else driver
        raise ConfigError(f"robot config driver.kind = {kind!r}; allowed {_names(_DRIVER)}")
    _check_fields("driver.", driver, _DRIVER[driver["kind"]])
    if driver["kind"] == "rosbridge":
        if "camera" in cfg:
            raise ConfigError(
                "robot config camera: the rosbridge driver takes its frames from the bridge "
                "(driver.topics color, depth, info); leave camera out"
            )
        return cfg
    camera = cfg.get("camera", {})
    if not isinstance(camera, dict) or camera.get("kind") not in _CAMERA:
        kind = camera.get("kind") if isinstance(camera, dict) else camera
        raise ConfigError(f"robot config camera.kind = {kind!r}; allowed {_names(_CAMERA)}")
    _check_fields("camera.", camera, _CAMERA[camera["kind"]])
    if camera["kind"] == "bag":
        for key in ("path", "color_topic", "depth_topic"):
            if key not in camera:
                raise ConfigError(f"robot config camera.{key}: missing (a bag camera needs it)")
        if ("info_topic" in camera) == ("intrinsics" in camera):
            raise ConfigError("robot config camera: give one of info_topic or intrinsics")
    intr = camera.get("intrinsics")
    if intr is not None and (len(intr) != 4 or not all(isinstance(v, _NUMBER) for v in intr)):
        raise ConfigError(f"robot config camera.intrinsics = {intr!r}; expected [fx, fy, cx, cy]")
    return cfg


def scene_of_config(cfg: dict):
    """The scene of a robot.json config: its "scene" (a name or an MJCF path) or its "room"."""
    from jaxsearch.scenes import resolve, scene_from_spec
    from jaxsearch.scenes.procedural import SceneSpec, box_between

    if "room" in cfg:
        room = cfg["room"]
        try:
            size = tuple(float(v) for v in room["size_m"])
            obstacles = room.get("obstacles", [])
            boxes = tuple(box_between(o["lo"], o["hi"], "furniture") for o in obstacles)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"robot config 'room': {exc!r}; expected size_m and obstacles"
            ) from exc
        if len(size) != 3 or min(size) <= 0:
            raise ConfigError(f"robot config room.size_m = {size}; expected [w, d, h] > 0")
        return scene_from_spec(SceneSpec("room", size, boxes))
    if "scene" not in cfg:
        raise ConfigError("robot config needs 'scene' (name or MJCF path) or 'room'")
    return resolve(cfg["scene"])


def _camera(spec: dict):
    from jaxsearch.robot.sources import RGBDSource, StereoSource
    from jaxsearch.robot.stereo import StereoCalibration

    kind = spec.get("kind")
    if kind == "stereo":
        calib = StereoCalibration.load(spec["calibration"])
        return StereoSource(
            calib,
            left=spec.get("left"),
            right=spec.get("right"),
            side_by_side=spec.get("side_by_side"),
            max_disparity=int(spec.get("max_disparity", 128)),
        )
    if kind == "rgbd":
        return RGBDSource.from_folder(
            spec["folder"], spec["intrinsics"], float(spec.get("depth_scale_m", 0.001))
        )
    if kind == "bag":
        from jaxsearch.robot.bag_source import BagSource

        return BagSource(**{k: v for k, v in spec.items() if k != "kind"})
    raise ConfigError(f"robot config camera.kind = {kind!r}; allowed {_names(_CAMERA)}")


class _Primed:
    """A camera source whose first frame is read at once (to size the recognizer) and then
    served as the first look's frame."""

    def __init__(self, source):
        self.source = source
        self._first = source.read_posed() if hasattr(source, "read_posed") else source.read()
        self.first = self._first[:3]
        self._pending = True

    def read_posed(self):
        """(rgb, depth, intrinsics, pose or None)."""
        if self._pending:
            self._pending = False
            return (*self._first, None)[:4]
        if hasattr(self.source, "read_posed"):
            return self.source.read_posed()
        return (*self.source.read(), None)

    def read(self):
        return self.read_posed()[:3]


def _driver(cfg: dict, world, config, start: int):
    """(driver, intrinsics, (width, height)) of the config's driver and camera."""
    from jaxsearch.robot.drivers import ConsoleDriver, SourceDriver

    spec = cfg.get("driver", {"kind": "console"})
    if spec["kind"] == "rosbridge":
        from jaxsearch.robot.rosbridge import RosbridgeDriver

        driver = RosbridgeDriver(config, **{k: v for k, v in spec.items() if k != "kind"})
        intr, size = driver.camera_info()
        return driver, intr, size
    source = _Primed(_camera(cfg.get("camera", {})))
    rgb, _, intr = source.first  # the first frame fixes the recognizer's size and focal length
    if spec["kind"] == "replay":
        driver = SourceDriver(source, world, config, start, spec.get("recorded_pose", True))
    else:
        driver = ConsoleDriver(source, world, config, start)
    return driver, intr, (rgb.shape[1], rgb.shape[0])


def cmd_run(a: argparse.Namespace) -> int:
    import numpy as np

    from jaxsearch.attention import Attention
    from jaxsearch.recognizer import Recognizer, RecognizerConfig
    from jaxsearch.rendered import TEMPLATE_PATH, belief_world
    from jaxsearch.robot.session import Searcher, SessionLog, run_session, session_meta
    from jaxsearch.scene_world import voxelize

    try:
        cfg = json.loads(Path(a.config).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"robot config {a.config}: {exc}") from exc
    check_robot_config(cfg)
    _check_mcap(cfg.get("mcap"))
    from jaxsearch.config import StaticConfig

    config = StaticConfig(max_actions=cfg.get("max_actions", 60))
    params = _params(cfg.get("attention", True))
    world = belief_world(voxelize(scene_of_config(cfg), config))  # the simulator's belief support
    start = cfg.get("start_position", 0)
    driver, intr, (width, height) = _driver(cfg, world, config, start)
    recognizer = Recognizer(RecognizerConfig(), intr, width, height)
    attention = Attention(np.load(TEMPLATE_PATH))
    searcher = Searcher(world, config, params, recognizer, attention)
    meta = session_meta(
        cfg.get("scene", "room"), config, params, start,
        driver=cfg.get("driver", {"kind": "console"})["kind"],
        intrinsics=[float(v) for v in intr], robot_config=cfg,
    )  # fmt: skip
    log = SessionLog(cfg.get("out", "sessions/run"), meta)
    try:
        decisions = run_session(searcher, driver, log, start, progress=_print_decision)
    finally:
        if hasattr(driver, "close"):
            driver.close()
    print(f"{len(decisions)} decisions logged in {log.folder}")
    _export_mcap(log.folder, cfg.get("mcap"))
    return 0
