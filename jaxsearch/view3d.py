"""Searches in 3D: a Rerun recording (``.rrd``, ``pip install 'jaxsearch[viz]'``) of a simulated
episode or of a robot session, for the Rerun viewer (``rerun search.rrd``).

Entities (world frame z up, metres; timelines ``action``, the decision's index, and
``search_time``, the search's clock in s):

* ``world/obstacles`` (static): the obstacle voxels with a free face, as boxes;
  ``world/positions`` (static): the candidate robot positions on the floor;
* ``world/belief``: the admissible voxels holding the most probability after each decision
  (those with p >= ``share`` x max p, at most ``max_points``), coloured by p / max p (viridis);
* ``world/raised``: the voxels a look's saliency raised (rendered searches with attention);
* ``world/known_obstacles``: with unknown boundaries, the voxels the robot's map knows occupied;
* ``world/robot``: the base's pose; ``world/camera``: the camera's pose (optical frame, x right,
  y down, z forward) with its pinhole (the frustum), and under it ``image``, ``depth`` and
  ``saliency`` (the fused salient map) of each look;
* ``search/p_out`` and ``search/p_max`` (scalars) and ``search/decisions`` (a text log).

:func:`record_trace` takes a trace (:meth:`jaxsearch.rendered.RenderedSearch.trace` or
:func:`jaxsearch.sim.trace.abstract_trace`); :func:`record_session` a session folder.  The
file is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from jaxsearch.errors import SessionError, require_extra
from jaxsearch.robot.ros_msgs import optical_rotation

SHARE = 0.01
MAX_POINTS = 20_000


def surface_voxels(occupancy: np.ndarray) -> np.ndarray:
    """i64[K, 3] the indices of occupied voxels with at least one free (or off-grid) 6-neighbour:
    what a viewer shows of the obstacles."""
    occ = np.asarray(occupancy, bool)
    padded = np.pad(occ, 1, constant_values=False)
    inner = np.ones_like(occ)
    for axis in range(3):
        for shift in (-1, 1):
            inner &= np.roll(padded, shift, axis=axis)[1:-1, 1:-1, 1:-1]
    return np.argwhere(occ & ~inner)


def shown_voxels(p: np.ndarray, share: float = SHARE, max_points: int = MAX_POINTS) -> np.ndarray:
    """i64[K] the indices of the voxels with p >= share * max p, the largest ``max_points``
    of them (all of them for a belief without mass)."""
    p = np.asarray(p)
    top = p.max() if p.size else 0.0
    idx = np.flatnonzero(p >= share * top) if top > 0 else np.arange(0)
    if idx.size > max_points:
        idx = idx[np.argsort(-p[idx], kind="stable")[:max_points]]
    return np.sort(idx)


def _colors(values: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    return (colormaps["viridis"](np.clip(values, 0.0, 1.0))[:, :3] * 255).astype(np.uint8)


class Recording:
    """A Rerun recording being written to ``path`` (see the module docstring)."""

    def __init__(self, path, name: str = "jaxsearch"):
        """``name``: the recording's name in the viewer (its application id is "jaxsearch")."""
        self.rr = require_extra("rerun", "viz")
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise SessionError(f"recording {self.path}: the file must end in .rrd")
        if not self.path.parent.is_dir():
            raise SessionError(f"recording {self.path}: folder {self.path.parent} does not exist")
        self.tmp = self.path.with_name(self.path.name + ".partial")
        self.stream = self.rr.RecordingStream("jaxsearch")
        self.stream.save(self.tmp)
        self.stream.send_recording_name(name)
        self.stream.log("world", self.rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def log(self, entity: str, value, static: bool = False) -> None:
        self.stream.log(entity, value, static=static)

    def scene(self, occupancy, origin, voxel_size: float, positions) -> None:
        """The static obstacles and candidate positions."""
        rr = self.rr
        ijk = surface_voxels(occupancy)
        centres = np.asarray(origin) + (ijk + 0.5) * voxel_size
        half = np.full_like(centres, voxel_size / 2)
        grey = np.full((len(centres), 3), 150, np.uint8)
        self.log("world/obstacles", rr.Boxes3D(centers=centres, half_sizes=half, colors=grey), True)
        pos = np.asarray(positions, np.float64)
        floor = np.column_stack([pos, np.zeros(len(pos))])
        self.log("world/positions", rr.Points3D(floor, radii=0.05, colors=[70, 130, 255]), True)

    def camera(self, intrinsics, width: int, height: int) -> None:
        """The camera's pinhole (static: one camera)."""
        fx, fy, cx, cy = (float(v) for v in intrinsics)
        k = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
        pinhole = self.rr.Pinhole(
            image_from_camera=k,
            resolution=[width, height],
            camera_xyz=self.rr.ViewCoordinates.RDF,
            image_plane_distance=0.5,
        )
        self.log("world/camera", pinhole, True)

    def step(
        self,
        index: int,
        time_s: float,
        centres: np.ndarray,
        p: np.ndarray,
        p_out: float,
        voxel_size: float,
        text: str,
        share: float = SHARE,
        max_points: int = MAX_POINTS,
    ) -> None:
        """The belief and the scalars after decision ``index`` (the timelines set to it)."""
        rr = self.rr
        self.stream.set_time("action", sequence=int(index))
        self.stream.set_time("search_time", duration=float(time_s))
        idx = shown_voxels(p, share, max_points)
        top = float(np.max(p)) if len(p) else 0.0
        colors = _colors(p[idx] / top) if top > 0 else np.zeros((0, 3), np.uint8)
        belief = rr.Points3D(centres[idx], colors=colors, radii=voxel_size / 2)
        self.log("world/belief", belief)
        self.log("search/p_out", rr.Scalars([float(p_out)]))
        self.log("search/p_max", rr.Scalars([top]))
        self.log("search/decisions", rr.TextLog(text))

    def pose(self, x: float, y: float, yaw: float, cam_pos=None, cam_axes=None) -> None:
        rr = self.rr
        q = [0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))]
        self.log("world/robot", rr.Transform3D(translation=[x, y, 0.0], quaternion=q))
        if cam_pos is not None:
            rot = optical_rotation(cam_axes)
            self.log("world/camera", rr.Transform3D(translation=cam_pos, mat3x3=rot))

    def look(self, rgb=None, depth=None, salient=None) -> None:
        rr = self.rr
        if rgb is not None:
            self.log("world/camera/image", rr.Image(np.asarray(rgb)))
        if depth is not None:
            self.log("world/camera/depth", rr.DepthImage(np.asarray(depth, np.float32), meter=1.0))
        if salient is not None:
            self.log("world/camera/saliency", rr.Image(np.asarray(salient, np.float32)))

    def points(self, entity: str, points: np.ndarray, color, radius: float) -> None:
        self.log(entity, self.rr.Points3D(points, colors=color, radii=radius))

    def close(self) -> Path:
        self.stream.flush()
        self.stream.disconnect()
        os.replace(self.tmp, self.path)
        return self.path

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, kind, *_) -> None:
        """A failed recording leaves no partial file behind (a finished one is closed by
        :meth:`close`)."""
        if kind is not None:
            self.stream.disconnect()
            self.tmp.unlink(missing_ok=True)


def _describe(kind: str, position: int, view: int, found: bool, actions: int) -> str:
    what = f"look view {view}" if kind == "look" else "move"
    return f"{actions:3d} actions: {what} at position {position}" + (" (found)" if found else "")


def record_trace(
    out,
    world,
    config,
    trace: Iterable[dict],
    frames=None,
    salient=None,
    name: str = "jaxsearch episode",
    share: float = SHARE,
    max_points: int = MAX_POINTS,
    view=None,
) -> Path:
    """A recording of one episode's trace (one dict per decision, as the traces give them).
    ``frames``: for rendered episodes, each look's :class:`~jaxsearch.frame.Frame` (None for
    moves), ``salient``: each look's fused salient map f32[H, W] (or None); ``view``: the
    episode's :class:`~jaxsearch.params.ViewGeometry` (``Params.view``; default its
    defaults), whose view grid numbers the looks."""
    with Recording(out, name) as rec:
        args = (list(trace), frames, salient, share, max_points, view)
        _trace_entities(rec, world, config, *args)
        return rec.close()


def _trace_entities(rec, world, config, trace, frames, salient, share, max_points, view) -> None:
    from jaxsearch.config import ViewGeometry, view_angles
    from jaxsearch.robot.session import camera_pose

    centres = np.asarray(world.admissible_centers)
    vs = float(world.voxel_size)
    rec.scene(np.asarray(world.occupancy), np.asarray(world.origin), vs, world.positions)
    angles = np.asarray(view_angles(config, view or ViewGeometry()))
    frames = frames or [None] * len(trace)
    salient = salient or [None] * len(trace)
    if any(f is not None for f in frames):
        f0 = next(f for f in frames if f is not None)
        rec.camera(np.asarray(f0.intrinsics), f0.rgb.shape[1], f0.rgb.shape[0])
    for k, (s, frame, sal_map) in enumerate(zip(trace, frames, salient, strict=True)):
        position = int(s["position"])
        look = not s["moved_now"]
        view = -1
        if look:
            gap = np.abs(angles - np.array([s["pan"], s["tilt"]])).sum(axis=1)
            view = int(np.argmin(gap))
        text = _describe("look" if look else "move", position, view, bool(s["found"]),
                         int(s["actions"]))  # fmt: skip
        rec.step(k, float(s["time_s"]), centres, s["p"], float(s["p_out"]), vs, text,
                 share, max_points)  # fmt: skip
        xy = np.asarray(world.positions[position], np.float64)
        yaw = float(world.position_yaw[position])
        cam = camera_pose(world, config, position, float(s["pan"]), float(s["tilt"]))
        rec.pose(float(xy[0]), float(xy[1]), yaw, *cam)
        if frame is not None:
            rec.look(np.asarray(frame.rgb), np.asarray(frame.depth), sal_map)
        raised = np.flatnonzero(np.asarray(s["saliency"]) > 0)
        rec.points("world/raised", centres[raised], [255, 140, 0], vs / 2)
        known = s.get("known_map")
        if known is not None and np.size(known):
            occ = np.unravel_index(np.flatnonzero(np.asarray(known) == 2), world.occupancy.shape)
            pts = np.asarray(world.origin) + (np.column_stack(occ) + 0.5) * vs
            rec.points("world/known_obstacles", pts, [220, 60, 60], vs / 2)


def record_session(folder, out, share: float = SHARE, max_points: int = MAX_POINTS) -> Path:
    """A recording of a robot session folder (:mod:`jaxsearch.robot.session`): its frames, the
    camera's and the robot's logged poses, and the belief after each decision.  The scene is
    rebuilt from session.json for the obstacles and positions; a session logs no saliency
    maps, so none are shown."""
    from jaxsearch.config import config_from_dict
    from jaxsearch.rendered import belief_world
    from jaxsearch.robot.cli import scene_of_config
    from jaxsearch.robot.session import SessionLog
    from jaxsearch.scene_world import voxelize

    require_extra("rerun", "viz")  # before any work
    log = SessionLog(folder)
    meta, decisions = log.meta, log.decisions()
    if not decisions:
        raise SessionError(f"{log.folder / 'decisions.jsonl'} holds no decision: nothing to show")
    try:
        config = config_from_dict(meta["config"])
        spec = meta.get("robot_config") or {"scene": meta["scene"]}
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"{log.folder / 'session.json'}: {exc!r}") from exc
    world = belief_world(voxelize(scene_of_config(spec), config))
    centres = log.voxels()
    vs = float(world.voxel_size)
    with Recording(out, f"jaxsearch session {log.folder.name}") as rec:
        _session_entities(rec, log, world, meta, decisions, centres, vs, share, max_points)
        return rec.close()


def _session_entities(rec, log, world, meta, decisions, centres, vs, share, max_points) -> None:
    rec.scene(np.asarray(world.occupancy), np.asarray(world.origin), vs, world.positions)
    looks = [d for d in decisions if d["kind"] == "look"]
    if looks:
        rgb, _ = log.frame_pixels(looks[0]["step"])
        rec.camera(meta["intrinsics"], rgb.shape[1], rgb.shape[0])
    for k, d in enumerate(decisions):
        belief = np.load(log.folder / "belief" / f"{d['step']:04d}.npz")
        text = _describe(d["kind"], d["position"], d["view"], d["found"], d["actions"])
        rec.step(k, d["time_s"], centres, belief["p"], float(belief["p_out"]), vs, text,
                 share, max_points)  # fmt: skip
        x, y, yaw = d.get("pose", (0.0, 0.0, 0.0))
        rec.pose(x, y, yaw, d.get("camera_pos"), d.get("camera_axes"))
        if d["kind"] == "look":
            rgb, mm = log.frame_pixels(d["step"])
            rec.look(rgb, np.where(mm > 0, mm * 0.001, np.nan))


def record_rendered_episode(search, params, seed: int, episode: int, out, **kw) -> Path:
    """Episode ``episode`` of seed ``seed`` of a :class:`~jaxsearch.rendered.RenderedSearch`
    (the draws of its ``run``), with each look's frame and, with attention, its salient map."""
    import jax

    from jaxsearch import sim
    from jaxsearch.params import canonical_params

    prm = canonical_params(params)
    draws = sim.draw_ids(
        sim.run_key(seed), search.world, search.config, prm, np.array([episode], np.int32),
        search.candidates,
    )  # fmt: skip
    one = jax.tree.map(lambda x: x[0], draws)
    trace = search.trace(one, params)
    render = jax.jit(search.frame)
    maps = jax.jit(lambda rgb: search.attention.maps(rgb[None], prm.attention).salient[0])
    frames, salient = [], []
    for s in trace:
        if s["moved_now"]:
            frames.append(None)
            salient.append(None)
            continue
        frame = render(s["position"], s["pan"], s["tilt"], one.target_index, one.target_yaw)
        frames.append(frame)
        salient.append(maps(frame.rgb) if bool(prm.attention.enabled) else None)
    name = f"jaxsearch {search.world.name} seed {seed} episode {episode} (rendered)"
    return record_trace(
        out, search.world, search.config, trace, frames, salient, name, view=params.view, **kw
    )


def record_abstract_episode(world, config, params, seed: int, episode: int, out, policy=None,
                            **kw) -> Path:  # fmt: skip
    """Episode ``episode`` of seed ``seed`` of an abstract run (no frames)."""
    from jaxsearch.policies import GREEDY
    from jaxsearch.sim.trace import abstract_trace

    trace = abstract_trace(world, config, params, seed, episode, policy or GREEDY)
    name = f"jaxsearch {world.name} seed {seed} episode {episode} (abstract)"
    return record_trace(out, world, config, trace, name=name, view=params.view, **kw)
