"""A search session on a robot: the simulator's functions driving a real (or simulated) robot.

:class:`Searcher` binds, for one world, exactly the functions a rendered simulation uses:
``planner.score_position`` + the policy's ``decide`` (where to look or go next), the
recognizer's verdict and :func:`jaxsearch.attention.look_saliency` on a frame (an
:class:`~jaxsearch.sim.Observation`), and :func:`jaxsearch.sim.apply` (the belief update,
eq. (2), and the saliency update).  With unknown boundaries (``StaticConfig.boundaries``) the
session also starts with the primary scan and maps each frame's depth
(:func:`jaxsearch.depth_map.frame_map`: everything the camera shows, the target too, since a
robot cannot tell it apart before it recognizes it; where the robot stands it takes the near
field from the world it was given, the stand-in for its short-range sensing).
:func:`run_session` loops: decide, command the driver (point the pan-tilt or move the base),
take a frame, perceive, update, log.

The log (:class:`SessionLog`) is a folder: ``session.json`` (scene, config, params, the
start), ``decisions.jsonl`` (one line per decision, flushed and fsynced as it is made),
``frames/NNNN.png`` (colour) and ``frames/NNNN_depth.png`` (16-bit millimetres, 0 = unknown),
``belief/NNNN.npz`` (p, p_out after the decision) and ``belief/voxels.npz`` (the voxel
centres of p).  A look's line also holds its frame's camera pose (``camera_pos``,
``camera_axes``).  Frames are perceived as they are stored (8-bit colour, millimetre depth), so
a replay from the folder sees exactly the same input.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Protocol

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import boundaries, depth_map, geometry, sim
from jaxsearch.attention import look_saliency
from jaxsearch.config import (
    Params,
    StaticConfig,
    config_to_dict,
    params_to_dict,
    view_angles,
)
from jaxsearch.errors import SessionError
from jaxsearch.frame import Frame
from jaxsearch.params import canonical_params
from jaxsearch.planner import score_position
from jaxsearch.policies import GREEDY, Policy
from jaxsearch.policies import decide as decide_one
from jaxsearch.recognizer import map_frames
from jaxsearch.world import World, camera_height


class Driver(Protocol):
    """What the session needs from a robot (units: m, rad)."""

    def point(self, pan: float, tilt: float) -> None:
        """Turn the pan-tilt unit (relative to the base's heading)."""

    def move_to(self, position: int, x: float, y: float, yaw: float) -> None:
        """Drive the base to candidate position ``position`` at (x, y), heading yaw."""

    def capture(self) -> Frame:
        """A frame from the camera at the current pose (Frame.cam_pos / cam_axes set)."""

    def pose(self) -> tuple[float, float, float]:
        """The base's pose (x, y, yaw) as the robot reports it (logged with each decision)."""


@dataclasses.dataclass
class Decision:
    """One decision of a session (a look or a move) as logged."""

    step: int
    kind: str  # "look" | "move"
    position: int  # candidate position after the decision
    view: int  # view index of a look (-1 for a move)
    pan: float
    tilt: float
    found: bool
    actions: int
    time_s: float

    def key(self) -> tuple:
        """What a replay must reproduce exactly."""
        return (self.kind, self.position, self.view, self.found, self.actions)


class Searcher:
    """The simulator's decide / perceive / apply functions for one world (jitted once each).

    Args:
        world, config, params: as for a rendered search.
        recognizer: a :class:`jaxsearch.recognizer.Recognizer` for the camera's frames.
        attention: a :class:`jaxsearch.attention.Attention` (used when
            ``params.attention.enabled``).
        policy: where to look or move (default the paper's greedy policy).
    """

    def __init__(
        self,
        world: World,
        config: StaticConfig,
        params: Params,
        recognizer,
        attention,
        policy: Policy = GREEDY,
    ):
        sim.check_policy(policy, config)
        unknown = config.boundaries == "unknown"
        if unknown and world.mapping is None:  # the looks map from the camera's depth
            world = boundaries.with_map(world, config, lines_of_sight=False)
        self.world, self.config = world, config
        self.params = canonical_params(params)
        tables = sim.view_tables(world, config, self.params)
        self.angles = np.asarray(view_angles(config, self.params))

        def decide(state, prm):
            scores = score_position(tables, state.position, state.p)
            action = decide_one(policy, state, scores, world, config, prm, tables)
            return boundaries.with_scan(state, action, world, config)

        def perceive(frame, prm):
            def one(fr):
                found = recognizer(fr.rgb, fr.depth).detected
                return found, look_saliency(attention, fr, world, prm, config)

            # as a loop body (map_frames): XLA's CPU backend failed to compile this top-level
            found, sal = map_frames(one, jax.tree.map(lambda x: x[None], frame))
            mapped = None
            if unknown:  # everything the frame's depth shows, the target included
                mapped = depth_map.frame_map(
                    frame, world.shape, world.origin, world.voxel_size, config.max_range_m
                )
            return sim.Observation(found=found[0], saliency=sal[0], mapped=mapped)

        def advance(state, action, obs, prm):
            return sim.apply(state, action, obs, world, tables, config, prm)

        self._decide = jax.jit(decide)
        self._perceive = jax.jit(perceive)
        self._advance = jax.jit(advance)

    def reset(self, start_position: int) -> sim.EpisodeState:
        if not 0 <= start_position < self.world.num_positions:
            raise ValueError(
                f"start position {start_position} not in [0, {self.world.num_positions - 1}]"
            )
        draws = sim.Draws(
            start_position=np.int32(start_position),
            target_index=np.int32(0),  # the real target's place is unknown: not used
            target_yaw=np.float32(0.0),
            findable=np.bool_(True),
            detect_u=np.zeros((0,), np.float32),
        )
        return sim.reset_from_draws(draws, self.world, self.config, self.params, None, True)

    def decide(self, state) -> sim.Action:
        """The policy's action for the state (move, position, view)."""
        return self._decide(state, self.params)

    def perceive(self, frame: Frame) -> sim.Observation:
        """The recognizer's verdict and the voxel saliency of a frame."""
        return self._perceive(frame, self.params)

    def advance(self, state, action: sim.Action, obs: sim.Observation) -> sim.EpisodeState:
        """The state after the action and its observation (:func:`jaxsearch.sim.apply`)."""
        return self._advance(state, action, obs, self.params)

    def no_observation(self) -> sim.Observation:
        """The observation given with a move (no frame; with unknown boundaries an empty map,
        so that moves and looks share one compiled update)."""
        mapped = None
        if self.config.boundaries == "unknown":
            mapped = jnp.zeros((int(np.prod(self.world.shape)),), jnp.uint8)
        return sim.Observation(
            found=jnp.bool_(False),
            saliency=jnp.zeros((self.world.num_admissible,), jnp.float32),
            mapped=mapped,
        )


def camera_pose(
    world: World, config: StaticConfig, position: int, pan: float, tilt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(cam_pos f32[3], cam_axes f32[3, 3]) of the camera at a candidate position and view (the
    camera at the height the world was built for)."""
    xy = jnp.asarray(world.positions[position])
    pos = geometry.camera_position(xy, camera_height(world))
    axes = geometry.camera_axes(world.position_yaw[position], jnp.float32(pan), jnp.float32(tilt))
    return np.asarray(pos, np.float32), np.asarray(axes, np.float32)


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


class SessionLog:
    """A session folder (see the module docstring); every write is atomic or fsynced."""

    def __init__(self, folder: str | Path, meta: dict[str, Any] | None = None):
        self.folder = Path(folder)
        if meta is not None:
            logged = self.folder / "decisions.jsonl"
            if logged.exists() and logged.stat().st_size > 0:
                raise SessionError(f"{self.folder} already holds a session; choose a new folder")
            # a folder whose session failed before its first decision is taken again
            (self.folder / "frames").mkdir(parents=True, exist_ok=True)
            (self.folder / "belief").mkdir(exist_ok=True)
            atomic_write(self.folder / "session.json", json.dumps(meta, indent=2).encode())
            (self.folder / "decisions.jsonl").touch()

    @property
    def meta(self) -> dict[str, Any]:
        path = self.folder / "session.json"
        try:
            return json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise SessionError(f"{path} is missing: not a session folder") from exc
        except json.JSONDecodeError as exc:
            raise SessionError(f"{path} is not valid JSON: {exc}") from exc

    def store_frame(self, step: int, frame: Frame) -> Frame:
        """Write the frame (8-bit colour PNG, 16-bit mm depth PNG) and return it as stored."""
        rgb8 = np.clip(np.round(np.asarray(frame.rgb) * 255.0), 0, 255).astype(np.uint8)
        depth = np.asarray(frame.depth)
        mm = np.where(np.isfinite(depth), np.clip(np.round(depth * 1000.0), 0, 65535), 0)
        for suffix, img in (("", cv2.cvtColor(rgb8, cv2.COLOR_RGB2BGR)), ("_depth", mm)):
            ok, buf = cv2.imencode(".png", img.astype(np.uint16) if suffix else img)
            if not ok:
                raise SessionError(f"could not encode frame {step}{suffix}")
            atomic_write(self.folder / "frames" / f"{step:04d}{suffix}.png", buf.tobytes())
        return self.load_frame(step, frame.intrinsics, frame.cam_pos, frame.cam_axes)

    def frame_pixels(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(uint8 RGB [H, W, 3], uint16 depth [H, W] mm, 0 unknown) of a stored frame;
        SessionError naming a missing or corrupt file."""
        base = self.folder / "frames" / f"{step:04d}"
        color = cv2.imread(f"{base}.png", cv2.IMREAD_COLOR)
        depth = cv2.imread(f"{base}_depth.png", cv2.IMREAD_UNCHANGED)
        for name, img in ((f"{base}.png", color), (f"{base}_depth.png", depth)):
            if img is None:
                raise SessionError(f"frame file {name} is missing or not a readable PNG")
        if depth.dtype != np.uint16:
            raise SessionError(f"{base}_depth.png is {depth.dtype}; expected 16-bit depth")
        return cv2.cvtColor(color, cv2.COLOR_BGR2RGB), depth

    def load_frame(self, step: int, intrinsics, cam_pos, cam_axes) -> Frame:
        """A stored frame, validated (``Frame.from_arrays``); SessionError naming a missing or
        corrupt file."""
        base = self.folder / "frames" / f"{step:04d}"
        rgb, depth = self.frame_pixels(step)
        try:
            return Frame.from_arrays(rgb, depth, intrinsics, cam_pos, cam_axes, 0.001)
        except ValueError as exc:
            raise SessionError(f"frame {base}.png: {exc}") from exc

    def _store_npz(self, path: Path, **arrays) -> None:
        with open(path.with_name(path.name + ".tmp"), "wb") as fh:
            np.savez_compressed(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        path.with_name(path.name + ".tmp").replace(path)

    def store_belief(self, step: int, state) -> None:
        path = self.folder / "belief" / f"{step:04d}.npz"
        self._store_npz(path, p=np.asarray(state.p), p_out=np.asarray(state.p_out))

    def store_voxels(self, world: World) -> None:
        """``belief/voxels.npz``: the centres f32[A, 3] (m) of the admissible voxels, the order
        of every ``p`` in ``belief/``, and the voxel edge (m)."""
        centres = np.asarray(world.admissible_centers, np.float32)
        self._store_npz(
            self.folder / "belief" / "voxels.npz",
            centres=centres,
            voxel_size_m=np.float32(world.voxel_size),
        )

    def voxels(self) -> np.ndarray:
        """f32[A, 3] the belief's voxel centres (m); SessionError where they were not logged."""
        path = self.folder / "belief" / "voxels.npz"
        if not path.exists():
            raise SessionError(f"{path} is missing (a session logged before it was written)")
        return np.load(path)["centres"]

    def append(self, decision: Decision, extra: dict[str, Any] | None = None) -> None:
        line = json.dumps({**dataclasses.asdict(decision), **(extra or {})})
        with open(self.folder / "decisions.jsonl", "a") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def decisions(self) -> list[dict[str, Any]]:
        """The logged decisions; a torn last line (an interrupted write) is dropped and kept in
        ``self.torn_line`` (None when there is none)."""
        path = self.folder / "decisions.jsonl"
        if not path.exists():
            raise SessionError(f"{path} is missing: not a session folder")
        out = []
        self.torn_line = None
        lines = path.read_text().splitlines()
        for i, line in enumerate(lines):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                if i == len(lines) - 1:
                    self.torn_line = line  # torn by an interruption: kept for the report
                    break
                raise SessionError(f"{path} line {i + 1} is not valid JSON: {exc}") from exc
        return out


def session_meta(
    scene: str, config: StaticConfig, params: Params, start_position: int, **extra
) -> dict[str, Any]:
    return {
        "scene": scene,
        "config": config_to_dict(config),
        "params": params_to_dict(params),
        "start_position": int(start_position),
        **extra,
    }


def run_session(
    searcher: Searcher,
    driver: Driver,
    log: SessionLog | None,
    start_position: int,
    max_steps: int | None = None,
    progress=None,
) -> list[Decision]:
    """Search until found or the action budget is spent (or ``max_steps`` decisions).  Without
    a log (a replay), frames are perceived as the driver gives them and nothing is written."""
    state = searcher.reset(start_position)
    if log is not None:
        log.store_voxels(searcher.world)
    out: list[Decision] = []
    step = 0
    while not bool(state.done) and (max_steps is None or step < max_steps):
        action = searcher.decide(state)
        move, view = bool(action.move), int(action.view)
        camera = {}
        if move:
            state = searcher.advance(state, action, searcher.no_observation())
            pos = int(state.position)
            xy = np.asarray(searcher.world.positions[pos])
            driver.move_to(pos, float(xy[0]), float(xy[1]), float(searcher.world.position_yaw[pos]))
            pan = tilt = 0.0
            view, found = -1, False
        else:
            pan, tilt = (float(a) for a in searcher.angles[view])
            driver.point(pan, tilt)
            frame = driver.capture()
            if log is not None:
                frame = log.store_frame(step, frame)
            camera = {
                "camera_pos": np.asarray(frame.cam_pos).tolist(),
                "camera_axes": np.asarray(frame.cam_axes).tolist(),
            }
            obs = searcher.perceive(frame)
            state = searcher.advance(state, action, obs)
            found = bool(obs.found)
        decision = Decision(
            step=step,
            kind="move" if move else "look",
            position=int(state.position),
            view=int(view),
            pan=pan,
            tilt=tilt,
            found=found,
            actions=int(state.actions),
            time_s=float(state.time_s),
        )
        if log is not None:
            log.store_belief(step, state)
            log.append(decision, {"pose": [float(v) for v in driver.pose()], **camera})
        out.append(decision)
        if progress is not None:
            progress(decision)
        step += 1
    return out
