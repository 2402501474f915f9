"""Robot drivers for sessions: the simulator, an operator at the console, and a replay.

* :class:`ReplayDriver`: a recorded session's look frames, in order.
* :class:`SimDriver`: a rendered scene (built-in or MJCF) with the target placed; frames are
  rendered by the simulator's renderer (``RenderedSearch.frame``).
* :class:`ConsoleDriver`: prints each command, waits for the operator to confirm it (Enter) or
  to type the pose actually reached (``x y yaw_deg``), and takes frames from a camera source
  (``jaxsearch.robot.sources``).

:func:`record_sim` records a session with the simulator driver; :func:`replay` re-runs a
recorded session's decisions from its stored frames and reports whether each one matches.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxsearch import sim
from jaxsearch.config import Params, StaticConfig, config_from_dict, params_from_dict
from jaxsearch.frame import Frame
from jaxsearch.params import canonical_params
from jaxsearch.robot.session import (
    Searcher,
    SessionError,
    SessionLog,
    camera_pose,
    run_session,
    session_meta,
)


class _Commanded:
    """A driver whose robot is where it was commanded (a replay): commands only update it."""

    world = None
    position, pan, tilt = 0, 0.0, 0.0

    def point(self, pan: float, tilt: float) -> None:
        self.pan, self.tilt = pan, tilt

    def move_to(self, position: int, x: float, y: float, yaw: float) -> None:
        self.position = int(position)

    def pose(self) -> tuple[float, float, float]:
        xy = np.asarray(self.world.positions[self.position])
        return float(xy[0]), float(xy[1]), float(self.world.position_yaw[self.position])


class SimDriver(_Commanded):
    """The simulator as a robot: a :class:`jaxsearch.rendered.RenderedSearch` scene with the
    target at admissible voxel ``target_index`` turned to ``target_yaw`` (rad)."""

    def __init__(self, search, start_position: int, target_index: int, target_yaw: float):
        self.search, self.world = search, search.world
        self.position, self.pan, self.tilt = int(start_position), 0.0, 0.0
        self.target_index, self.target_yaw = int(target_index), float(target_yaw)
        self._render = jax.jit(search.frame)

    def capture(self) -> Frame:
        return self._render(
            np.int32(self.position),
            np.float32(self.pan),
            np.float32(self.tilt),
            np.int32(self.target_index),
            np.float32(self.target_yaw),
        )


class ConsoleDriver:
    """An operator drives the robot: commands are printed; the operator presses Enter when the
    robot is there, or types the measured pose ``x y yaw_deg`` (logged by ``on_pose``).  Frames
    come from ``source`` (a camera source with ``read() -> (rgb uint8, depth m, intrinsics)``),
    posed from the commanded position and pan-tilt."""

    def __init__(
        self,
        source,
        world,
        config,
        start_position: int = 0,
        input_fn: Callable[[str], str] = input,
        out=None,
    ):
        self.source, self.world, self.config = source, world, config
        self.input, self.out = input_fn, out or sys.stdout
        self.position, self.pan, self.tilt = int(start_position), 0.0, 0.0
        self.measured: tuple[float, float, float] | None = None  # the operator's last pose

    def _ask(self, command: str) -> None:
        print(command, file=self.out, flush=True)
        while True:
            reply = self.input("done? [Enter, or measured pose 'x y yaw_deg'] ").strip()
            if not reply:
                return
            try:
                x, y, yaw = (float(v) for v in reply.split())
            except ValueError:
                print(f"could not read {reply!r}: type three numbers or nothing", file=self.out)
                continue
            self.measured = (x, y, float(np.radians(yaw)))
            return

    def point(self, pan: float, tilt: float) -> None:
        self.pan, self.tilt = pan, tilt
        self._ask(f"POINT pan {np.degrees(pan):+.1f} deg, tilt {np.degrees(tilt):+.1f} deg")

    def pose(self) -> tuple[float, float, float]:
        """The pose the operator typed last, else the commanded position's."""
        if self.measured is not None:
            return self.measured
        xy = np.asarray(self.world.positions[self.position])
        return float(xy[0]), float(xy[1]), float(self.world.position_yaw[self.position])

    def move_to(self, position: int, x: float, y: float, yaw: float) -> None:
        self.position = int(position)
        self.measured = None
        self._ask(
            f"MOVE to position {position}: x {x:.2f} m, y {y:.2f} m, {np.degrees(yaw):.0f} deg"
        )

    def capture(self) -> Frame:
        rgb, depth, intrinsics = self.source.read()
        pos, axes = camera_pose(self.world, self.config, self.position, self.pan, self.tilt)
        return Frame.from_arrays(rgb, depth, intrinsics, pos, axes)


def searcher_for(scene: str, config: StaticConfig, params: Params):
    """(RenderedSearch of the scene, Searcher with its recognizer and attention)."""
    from jaxsearch.rendered import RenderedSearch
    from jaxsearch.scenes import resolve

    search = RenderedSearch(resolve(scene), config)
    searcher = Searcher(search.world, config, params, search.recognizer, search.attention)
    return search, searcher


def record_sim(
    scene: str,
    out: str | Path,
    seed: int = 0,
    placement: int = 0,
    params: Params | None = None,
    config: StaticConfig | None = None,
    max_steps: int | None = None,
    progress=None,
) -> tuple[SessionLog, list]:
    """Record a session with the simulator driver: placement ``placement`` of seed ``seed``
    (the draws of ``RenderedSearch.run``'s episode ``placement``) in ``scene``."""
    from jaxsearch.calibration import rendered_params

    config = config or StaticConfig()
    params = params or rendered_params()
    search, searcher = searcher_for(scene, config, params)
    draws = sim.draw_ids(
        sim.run_key(seed),
        search.world,
        config,
        canonical_params(params),
        np.array([placement], np.int32),
        search.candidates,
    )
    start, target, yaw = (
        int(draws.start_position[0]),
        int(draws.target_index[0]),
        float(draws.target_yaw[0]),
    )
    meta = session_meta(
        scene,
        config,
        params,
        start,
        driver="sim",
        seed=seed,
        placement=placement,
        target_index=target,
        target_yaw=yaw,
        intrinsics=[float(v) for v in search.renderer.intrinsics],
    )
    log = SessionLog(out, meta)
    driver = SimDriver(search, start, target, yaw)
    decisions = run_session(searcher, driver, log, start, max_steps, progress)
    return log, decisions


class ReplayDriver(_Commanded):
    """A recorded session as a robot: its look frames, in order, posed from the commands."""

    def __init__(self, log: SessionLog, world, config, start_position: int, intrinsics):
        self.log, self.world, self.config = log, world, config
        self.intrinsics = np.asarray(intrinsics, np.float32)
        self.position = int(start_position)
        self.looks = iter([d["step"] for d in log.decisions() if d["kind"] == "look"])

    def capture(self) -> Frame:
        step = next(self.looks, None)
        if step is None:
            raise SessionError(f"{self.log.folder}: the replay asked for more looks than logged")
        pos, axes = camera_pose(self.world, self.config, self.position, self.pan, self.tilt)
        return self.log.load_frame(step, self.intrinsics, pos, axes)


class SourceDriver(_Commanded):
    """A camera source as a robot, for replays of recordings such as bags: each look takes the
    source's next frame, posed by the source (``read_posed``, e.g. a bag's tf) where it gives a
    pose and ``use_recorded_pose``, else from the commanded position and pan-tilt."""

    def __init__(self, source, world, config, start_position: int, use_recorded_pose=True):
        self.source, self.world, self.config = source, world, config
        self.position, self.use_recorded_pose = int(start_position), use_recorded_pose

    def capture(self) -> Frame:
        if hasattr(self.source, "read_posed"):
            rgb, depth, intrinsics, pose = self.source.read_posed()
        else:
            (rgb, depth, intrinsics), pose = self.source.read(), None
        if pose is None or not self.use_recorded_pose:
            pose = camera_pose(self.world, self.config, self.position, self.pan, self.tilt)
        return Frame.from_arrays(rgb, depth, intrinsics, *pose)


def _report(logged: list[dict], mine: list, torn_line) -> dict[str, Any]:
    """A replay's report: every (step, logged key, replayed key) that differs (None for a side
    that lacks it), and how many logged decisions match."""
    theirs = [(d["kind"], d["position"], d["view"], d["found"], d["actions"]) for d in logged]
    mismatches = []
    for i in range(max(len(mine), len(theirs))):
        a = theirs[i] if i < len(theirs) else None
        b = mine[i].key() if i < len(mine) else None
        if a != b:
            mismatches.append((i, a, b))
    return {
        "steps": len(logged),
        "matching": len(logged) - sum(1 for _, a, _ in mismatches if a is not None),
        "mismatches": mismatches,
        "torn_line": torn_line,
    }


def _session_setup(meta: dict, where) -> tuple:
    try:
        config = config_from_dict(meta["config"])
        params = params_from_dict(meta["params"])
        return config, params, int(meta["start_position"]), meta["intrinsics"]
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"{where}: {exc!r}") from exc


def replay(folder: str | Path, progress=None, use_recorded_pose: bool = True) -> dict[str, Any]:
    """Re-run a recorded session from its stored frames through :func:`run_session` (the
    recording's own loop, with a :class:`ReplayDriver` and no log) and compare every decision
    with the logged one.  ``folder`` may also be a bag exported by
    :func:`jaxsearch.robot.bag_write.export_session` (an ``.mcap``, a ROS 2 bag folder or a
    ROS 1 ``.bag``): its frames then come through :class:`~jaxsearch.robot.bag_source.BagSource`
    as a live camera's would, posed by the bag's tf (``use_recorded_pose``) or by the commands.
    Returns {"steps", "matching", "mismatches": [(step, logged, replayed), ...], "torn_line"}
    (None for a decision one side lacks; the torn last line of an interrupted log, or None).
    A log with no decision, and frames missing or corrupt, raise SessionError naming the
    file."""
    from jaxsearch.robot.bag_source import is_bag

    if is_bag(folder):
        return _replay_bag(Path(folder), progress, use_recorded_pose)
    log = SessionLog(folder)
    meta = log.meta
    logged = log.decisions()
    if not logged:
        raise SessionError(f"{log.folder / 'decisions.jsonl'} holds no decision: nothing to replay")
    config, params, start, intrinsics = _session_setup(meta, log.folder / "session.json")
    _, searcher = searcher_for(meta["scene"], config, params)
    driver = ReplayDriver(log, searcher.world, config, start, intrinsics)
    mine = run_session(searcher, driver, None, start, max_steps=len(logged), progress=progress)
    return _report(logged, mine, log.torn_line)


def _replay_bag(path: Path, progress, use_recorded_pose: bool) -> dict[str, Any]:
    from jaxsearch.robot.bag_source import BagSource, session_from_bag
    from jaxsearch.robot.bag_write import FRAMES, TOPICS

    meta, logged = session_from_bag(path)
    config, params, start, _ = _session_setup(meta, f"{path} {TOPICS['session']}")
    _, searcher = searcher_for(meta["scene"], config, params)
    source = BagSource(
        path,
        TOPICS["color"],
        TOPICS["depth"],
        info_topic=TOPICS["info"],
        world_frame=FRAMES["world"],
        camera_frame=FRAMES["camera"],
    )
    try:
        driver = SourceDriver(source, searcher.world, config, start, use_recorded_pose)
        mine = run_session(searcher, driver, None, start, max_steps=len(logged), progress=progress)
    finally:
        source.close()
    return _report(logged, mine, None)
