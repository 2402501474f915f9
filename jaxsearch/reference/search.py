"""Plain NumPy reference: the same search algorithm, one episode at a time, in float64.

Written for clarity and as an honest speed peer: vectorized over voxels the way a competent
researcher would (per-position tables computed once per scene, one matrix-vector product per
decision), with Python loops only over steps.  It shares no code with the JAX implementation except
the input :class:`~jaxsearch.world.World` grids and the episode :class:`~jaxsearch.sim.Draws`,
so that agreement between the two is evidence that both are right.

This module is the search (greedy look-move, eq. (2), travel by Dijkstra, line of sight by
ray marching); :mod:`~jaxsearch.reference.attention` and :mod:`~jaxsearch.reference.recognizer`
hold the attention pipeline and the recognizer, written the same way.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from jaxsearch.config import DetectionProfile, Params, StaticConfig

__all__ = [
    "EpisodeOutcome",
    "ReferenceSearch",
    "camera_axes",
    "detection",
    "dijkstra",
    "faces",
    "first_best",
    "line_of_sight",
    "probe_share",
]


def camera_axes(yaw: float, pan: float, tilt: float) -> np.ndarray:
    """Rows right, up, forward of the camera frame, f64[3, 3]."""
    az = yaw + pan
    forward = np.array(
        [math.cos(tilt) * math.cos(az), math.cos(tilt) * math.sin(az), math.sin(tilt)]
    )
    right = np.array([math.sin(az), -math.cos(az), 0.0])
    up = np.cross(right, forward)
    return np.stack([right, up, forward])


def line_of_sight(
    occupancy: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    cam: np.ndarray,
    targets: np.ndarray,
    samples: int,
) -> np.ndarray:
    """bool[N]: no sample at fractions k/(samples+1) of the segment lies in an occupied voxel."""
    frac = np.arange(1, samples + 1) / (samples + 1)
    visible = np.ones(len(targets), dtype=bool)
    shape = np.array(occupancy.shape)
    for start in range(0, len(targets), 4096):  # bounded memory
        seg = targets[start : start + 4096] - cam
        pts = cam + frac[None, :, None] * seg[:, None, :]
        idx = np.floor((pts - origin) / voxel_size).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < shape), axis=-1)
        idx = np.clip(idx, 0, shape - 1)
        hit = occupancy[idx[..., 0], idx[..., 1], idx[..., 2]] & inside
        visible[start : start + 4096] = ~hit.any(axis=1)
    return visible


def probe_share(
    occupancy: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    cam: np.ndarray,
    centers: np.ndarray,
    visible: np.ndarray,
    samples: int,
    half_m: float,
) -> np.ndarray:
    """f64[A]: the share of the eight points at (+-1, +-1, +-1) * 2/3 * ``half_m`` around each
    centre that ``cam`` has a line of sight to, where ``visible`` (0 elsewhere)."""
    share = np.zeros(len(centers))
    idx = np.flatnonzero(visible)
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                pts = centers[idx] + np.array([sx, sy, sz]) * (2.0 / 3.0) * half_m
                share[idx] += line_of_sight(occupancy, origin, voxel_size, cam, pts, samples) / 8
    return share


FRUSTUM_SLACK = 1e-6  # jaxsearch.geometry.FRUSTUM_SLACK (a share of the distance)


def in_frustum(x, y, z, fov_h: float, fov_v: float) -> np.ndarray:
    """bool[N]: camera-frame points in front of the camera within both half-angles, up to
    FRUSTUM_SLACK times their distance outside a side plane."""
    slack = -FRUSTUM_SLACK * np.sqrt(x * x + y * y + z * z)
    return (
        (z > 0)
        & (math.tan(fov_h / 2) * z - np.abs(x) >= slack)
        & (math.tan(fov_v / 2) * z - np.abs(y) >= slack)
    )


def _g(x: np.ndarray, x0: float, sigma: float) -> np.ndarray:
    return np.exp(-0.5 * (np.maximum(x - x0, 0.0) / sigma) ** 2)


def detection(
    cam_coords: np.ndarray,
    visible: np.ndarray,
    prof: DetectionProfile,
    fov_h: float,
    fov_v: float,
    rise_m: np.ndarray,
    seen_fraction: np.ndarray | None = None,
) -> np.ndarray:
    """Hard b for camera-frame points f64[N, 3] lying ``rise_m`` (f64[N], m) above the optical
    centre, a share ``seen_fraction`` (f64[N]; None: all) of whose probe points is seen (see
    jaxsearch.sensor for the profile)."""
    x, y, z = cam_coords[:, 0], cam_coords[:, 1], cam_coords[:, 2]
    d = np.sqrt(x * x + y * y + z * z)
    alpha = np.arctan2(np.sqrt(x * x + y * y), z)
    frustum = in_frustum(x, y, z, fov_h, fov_v)
    inside = frustum & (d >= float(prof.d_min_m)) & (d <= float(prof.d_max_m)) & visible
    # clearance inside the nearest side plane of the frustum (m), and the elevation (rad)
    edge = np.minimum(
        z * math.sin(fov_h / 2) - np.abs(x) * math.cos(fov_h / 2),
        z * math.sin(fov_v / 2) - np.abs(y) * math.cos(fov_v / 2),
    )
    elevation = np.arcsin(np.clip(np.asarray(rise_m) / np.maximum(d, 1e-9), -1.0, 1.0))
    steep = np.where(elevation >= 0, elevation, -float(prof.elevation_down_scale) * elevation)
    b = float(prof.b_max) * _g(d, float(prof.d_plateau_m), float(prof.sigma_d_m))
    b = b * _g(-d, -float(prof.near_plateau_m), float(prof.sigma_near_m))
    b = b * _g(alpha, float(prof.alpha_plateau_rad), float(prof.sigma_alpha_rad))
    b = b * _g(-edge, -float(prof.edge_plateau_m), float(prof.sigma_edge_m))
    b = b * _g(steep, float(prof.elevation_plateau_rad), float(prof.sigma_elevation_rad))
    if seen_fraction is not None:
        hidden = 1.0 - np.asarray(seen_fraction, np.float64)
        b = b * np.exp(-float(prof.hidden_rate) * hidden)
    return np.where(inside, np.maximum(b, 1e-30), 0.0)


def faces(target: np.ndarray, yaw: float, cam: np.ndarray, limit: float) -> bool:
    bearing = math.atan2(cam[1] - target[1], cam[0] - target[0])
    diff = (bearing - yaw + math.pi) % (2 * math.pi) - math.pi
    return abs(diff) <= limit + 1e-12


def dijkstra(free: np.ndarray, source: tuple[int, int], cell: float) -> np.ndarray:
    """8-connected shortest paths on the floor map without corner cutting, f64[X, Y] (m)."""
    nx, ny = free.shape
    dist = np.full(free.shape, np.inf)
    if not free[source]:
        return dist
    dist[source] = 0.0
    heap = [(0.0, source)]
    moves = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy]
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if d > dist[x, y]:
            continue
        for dx, dy in moves:
            u, v = x + dx, y + dy
            if not (0 <= u < nx and 0 <= v < ny and free[u, v]):
                continue
            if dx and dy and not (free[x + dx, y] and free[x, y + dy]):
                continue
            nd = d + math.hypot(dx, dy) * cell
            if nd < dist[u, v]:
                dist[u, v] = nd
                heapq.heappush(heap, (nd, (u, v)))
    return dist


@dataclass
class EpisodeOutcome:
    found: bool
    actions: int
    time_s: float
    distance_m: float
    moves: int
    views: list[int]
    positions: list[int]
    final_p_out: float
    scan_looks: int = 0
    region_voxels: int = -1  # unknown boundaries only
    map_known_fraction: float = 1.0
    look_time_s: list[float] = field(default_factory=list)  # time when each look ends
    look_distance_m: list[float] = field(default_factory=list)


def first_best(scores: np.ndarray, rtol: float = 1e-5) -> int:
    """Lowest index among the scores within ``rtol`` (relative) of the maximum."""
    best = scores.max()
    if not np.isfinite(best):
        return 0
    return int(np.flatnonzero(scores >= best - rtol * abs(best))[0])


class ReferenceSearch:
    """The search algorithm for one scene, in NumPy; tables are built once at construction."""

    def __init__(
        self, world, config: StaticConfig, params: Params, probe_half_m: float | None = None
    ):
        """Tables of ``world``; a world with probes (``World.probes_seen``) needs the target's
        half edge ``probe_half_m`` (m), from which the reference marches its own probes."""
        if world.probes_seen is not None and probe_half_m is None:
            raise ValueError("probe_half_m: the world has probes; give the target's half edge (m)")
        self.config = config
        self.params = params
        self.occupancy = np.asarray(world.occupancy)
        self.origin = np.asarray(world.origin, np.float64)
        self.voxel_size = float(world.voxel_size)
        self.centers = np.asarray(world.admissible_centers, np.float64)
        self.positions = np.asarray(world.positions, np.float64)
        self.yaw = np.asarray(world.position_yaw, np.float64)
        self.cams = np.column_stack(
            [self.positions, np.full(len(self.positions), float(params.view.camera_height_m))]
        )
        tilts = np.asarray(params.view.tilt_rad, np.float64).ravel()
        self.angles = [(pan, tilt) for pan in config.pan_rad for tilt in tilts]
        free = np.asarray(world.floor_free)
        cells = np.floor((self.positions - self.origin[:2]) / self.voxel_size).astype(int)
        self.travel = np.stack(
            [dijkstra(free, tuple(c), self.voxel_size)[cells[:, 0], cells[:, 1]] for c in cells]
        )
        self.visible = []
        self.seen = []  # per position: share of each voxel's probes seen, or None
        self.b = []  # per position: f64[V, A]
        for j, cam in enumerate(self.cams):
            vis = line_of_sight(
                self.occupancy, self.origin, self.voxel_size, cam, self.centers, config.ray_samples
            )
            vis &= np.linalg.norm(self.centers - cam, axis=1) <= config.max_range_m
            self.visible.append(vis)
            seen = None
            if world.probes_seen is not None:
                seen = probe_share(
                    self.occupancy, self.origin, self.voxel_size, cam, self.centers, vis,
                    config.ray_samples, probe_half_m,
                )  # fmt: skip
            self.seen.append(seen)
            rows = []
            for pan, tilt in self.angles:
                coords = (self.centers - cam) @ camera_axes(self.yaw[j], pan, tilt).T
                rise = self.centers[:, 2] - cam[2]
                fov = (config.fov_h_rad, config.fov_v_rad)
                rows.append(detection(coords, vis, params.model, *fov, rise, seen))
            self.b.append(np.stack(rows))
        self.inside = [(bj > 0).astype(np.float64) for bj in self.b]
        self.union = np.stack([ins.max(axis=0) for ins in self.inside])

    def true_b(self, position: int, view: int, target_index: int, target_yaw: float) -> float:
        """Ground-truth detection probability of one look."""
        cam = self.cams[position]
        pan, tilt = self.angles[view]
        target = self.centers[target_index]
        coords = ((target - cam) @ camera_axes(self.yaw[position], pan, tilt).T)[None, :]
        vis = np.array([self.visible[position][target_index]])
        seen = self.seen[position]
        seen = None if seen is None else seen[[target_index]]
        cfg, prm = self.config, self.params
        rise = np.array([target[2] - cam[2]])
        b = detection(coords, vis, prm.truth, cfg.fov_h_rad, cfg.fov_v_rad, rise, seen)[0]
        return b if faces(target, target_yaw, cam, float(prm.facing_limit_rad)) else 0.0

    def findable(self, target_index: int, target_yaw: float) -> bool:
        """Whether some position and view can detect this target placement."""
        return any(
            self.true_b(j, v, target_index, target_yaw) > 0
            for j in range(len(self.cams))
            for v in range(len(self.angles))
        )

    def must_move(self, p: np.ndarray, pos: int) -> bool:
        """The move rule: every view at ``pos`` covers less than theta_move of ``p``."""
        return bool((self.inside[pos] @ p).max() < float(self.params.theta_move))

    def where_to_move(self, p: np.ndarray, pos: int) -> int:
        """The reachable other position whose union of influence ranges holds the most of
        ``p`` (divided by travel + look time with ``move_by_cost``); -1 when none is."""
        prm = self.params
        score = self.union @ p
        if bool(prm.move_by_cost):
            score = score / (self.travel[pos] / float(prm.speed_m_per_s) + float(prm.look_time_s))
        score[~np.isfinite(self.travel[pos])] = -np.inf
        score[pos] = -np.inf
        return first_best(score) if np.isfinite(score.max()) else -1

    def next_move(self, p: np.ndarray, pos: int, pan: float, tilt: float) -> int:
        """Where to move before the next look (-1: stay): the move rule's position when it
        fires (a policy with its own rule overrides this)."""
        return self.where_to_move(p, pos) if self.must_move(p, pos) else -1

    def look_costs(self, pan: float, tilt: float) -> np.ndarray:
        """t(f) of every view from the current pan and tilt (rad), f64[V] (attention off)."""
        prm = self.params
        pans = np.array([a[0] for a in self.angles])
        tilts = np.array([a[1] for a in self.angles])
        slew = np.maximum(
            np.abs(pans - pan) * float(prm.pan_time_s_per_rad),
            np.abs(tilts - tilt) * float(prm.tilt_time_s_per_rad),
        )
        return slew + float(prm.look_time_s)

    def where_to_look(self, p: np.ndarray, pos: int, pan: float, tilt: float) -> int:
        """The view at ``pos`` maximizing E(f) = P_Psi(f) / t(f)."""
        return first_best((self.b[pos] @ p) / self.look_costs(pan, tilt))

    def after_miss(self, p: np.ndarray, p_out: float, pos: int, view: int):
        """Eq. (2) after a missed look: (p', p_out')."""
        miss = p * (1.0 - self.b[pos][view])
        norm = p_out + miss.sum()
        return miss / norm, p_out / norm

    def replay(self, draws, i: int) -> EpisodeOutcome:
        """Run episode ``i`` of a batch of :class:`jaxsearch.sim.Draws` (any array type)."""
        return self.run_episode(
            int(draws.start_position[i]),
            int(draws.target_index[i]),
            float(draws.target_yaw[i]),
            np.asarray(draws.detect_u[i]),
        )

    def run_episode(
        self, start_position: int, target_index: int, target_yaw: float, detect_u
    ) -> EpisodeOutcome:
        """Search until found or the action budget is spent, using the given random draws."""
        prm = self.params
        n = len(self.centers)
        p_out = float(prm.p_out)
        p = np.full(n, (1.0 - p_out) / n)
        pos, pan, tilt = int(start_position), 0.0, 0.0
        time_s = distance = 0.0
        moves = 0
        views: list[int] = []
        positions: list[int] = []
        times: list[float] = []
        dists: list[float] = []
        found = False
        while len(views) < self.config.max_actions:
            new = self.next_move(p, pos, pan, tilt)
            if new >= 0:
                distance += self.travel[pos, new]
                time_s += self.travel[pos, new] / float(prm.speed_m_per_s)
                pos = new
                moves += 1
            view = self.where_to_look(p, pos, pan, tilt)
            time_s += self.look_costs(pan, tilt)[view]
            pan, tilt = self.angles[view]
            times.append(time_s)
            dists.append(distance)
            if self.logged_look(pos, view, views, positions, detect_u, target_index, target_yaw):
                found = True
                break
            p, p_out = self.after_miss(p, p_out, pos, view)
        return EpisodeOutcome(
            found, len(views), time_s, distance, moves, views, positions, p_out,
            look_time_s=times, look_distance_m=dists,
        )  # fmt: skip

    def logged_look(self, pos, view, views, positions, detect_u, target_index, target_yaw):
        """Log a look (``views``, ``positions``) and draw its detection: True when found."""
        views.append(view)
        positions.append(pos)
        return bool(detect_u[len(views) - 1] < self.true_b(pos, view, target_index, target_yaw))
