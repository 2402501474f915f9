"""The NumPy oracle of unknown-boundary search (:mod:`jaxsearch.boundaries`): the same rules,
one episode at a time, in float64, with its own ray marching, connected components for the
region and a dilation for the robot's disc (SciPy's ``ndimage``, a test dependency), Dijkstra
over the known floor and primary scan."""

from __future__ import annotations

import math

import numpy as np

from jaxsearch.reference.search import (
    EpisodeOutcome,
    ReferenceSearch,
    camera_axes,
    dijkstra,
    first_best,
    in_frustum,
)

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
TIE_M2 = 1e-4  # as jaxsearch.map_frontier.TIE_M2: squared distances this close are equal


def sees_all(occupancy, origin, voxel_size, cam, max_range_m, samples) -> np.ndarray:
    """bool[N]: line of sight from ``cam`` to every voxel centre (C order) within range, the
    voxel's own samples excepted."""
    occ = np.asarray(occupancy, bool)
    shape = np.array(occ.shape)
    idx = np.indices(occ.shape).reshape(3, -1).T
    centres = np.asarray(origin, np.float64) + (idx + 0.5) * voxel_size
    own = np.arange(len(centres))
    frac = np.arange(1, samples + 1) / (samples + 1)
    out = np.linalg.norm(centres - cam, axis=1) <= max_range_m
    for s in range(0, len(centres), 2048):
        seg = centres[s : s + 2048] - cam
        pts = cam + frac[None, :, None] * seg[:, None, :]
        ijk = np.floor((pts - origin) / voxel_size).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < shape), axis=-1)
        ijk = np.clip(ijk, 0, shape - 1)
        flat = np.ravel_multi_index((ijk[..., 0], ijk[..., 1], ijk[..., 2]), occ.shape)
        hit = inside & occ.reshape(-1)[flat] & (flat != own[s : s + 2048, None])
        out[s : s + 2048] &= ~hit.any(axis=1)
    return out


def inflate(blocked: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells within ``radius_cells`` (centre to centre) of a blocked cell."""
    from scipy import ndimage

    r = int(math.floor(radius_cells))
    dx, dy = np.mgrid[-r : r + 1, -r : r + 1]
    disc = dx * dx + dy * dy <= radius_cells**2
    return ndimage.binary_dilation(blocked, structure=disc)


def connected(passable: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """The passable voxels in a 6-connected component of passable voxels holding a seed."""
    from scipy import ndimage

    labels, _ = ndimage.label(passable, structure=ndimage.generate_binary_structure(3, 1))
    keep = np.unique(labels[seeds & passable])
    return np.isin(labels, keep[keep > 0])


def frame_map(depth, intrinsics, cam_pos, cam_axes, shape, origin, voxel_size, max_range_m):
    """u8[N]: :func:`jaxsearch.depth_map.frame_map` ray by ray in float64: each pixel's ray
    sampled every half voxel; a sample at least half a voxel short of the surface (and within
    the range) marks its voxel free, the surface point a hundredth of a voxel deep marks its
    voxel occupied (where within the range); occupied wins."""
    fx, fy, cx, cy = (float(x) for x in intrinsics)
    axes = np.asarray(cam_axes, np.float64)
    cam = np.asarray(cam_pos, np.float64)
    origin = np.asarray(origin, np.float64)
    step = voxel_size / 2
    t = (np.arange(int(np.ceil(max_range_m / step))) + 0.5) * step
    free, occupied = set(), set()

    def voxel(p):
        idx = np.floor((p - origin) / voxel_size).astype(int)
        if all(0 <= idx[a] < shape[a] for a in range(3)):
            return int(np.ravel_multi_index(tuple(idx), shape))
        return None

    for v, u in np.ndindex(*np.shape(depth)):
        d = float(depth[v, u])
        if not np.isfinite(d) or d <= 0:
            continue
        ray = np.array([(u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, 1.0])
        length = d * np.linalg.norm(ray)
        direction = (ray / np.linalg.norm(ray)) @ axes
        for tk in t[t <= min(length - step, max_range_m)]:
            free.add(voxel(cam + tk * direction))
        if length <= max_range_m:
            occupied.add(voxel(cam + (length + 0.01 * voxel_size) * direction))
    out = np.zeros(int(np.prod(shape)), np.uint8)
    out[[i for i in free if i is not None]] = FREE
    out[[i for i in occupied if i is not None]] = OCCUPIED
    return out


class ReferenceUnknownSearch(ReferenceSearch):
    """:class:`ReferenceSearch` with unknown boundaries (``config.boundaries`` "unknown")."""

    def __init__(self, world, config, params, probe_half_m=None, lines_of_sight=True):
        """``lines_of_sight`` False skips the ray marching: the oracle then grows regions,
        plans moves and scans but cannot map a look itself (a rendered search's maps come from
        its frames)."""
        super().__init__(world, config, params, probe_half_m)
        self.shape = tuple(int(n) for n in np.shape(world.occupancy))
        idx = np.indices(self.shape).reshape(3, -1).T
        self.all_centres = self.origin + (idx + 0.5) * self.voxel_size
        self.occ_flat = self.occupancy.reshape(-1)
        self.adm_index = np.asarray(world.admissible_index)
        built = dict(world.built_with)
        self.robot_height = float(built["robot_height_m"])
        self.robot_radius = float(built["robot_radius_m"])
        self.sees = [
            sees_all(self.occupancy, self.origin, self.voxel_size, cam, config.max_range_m,
                     config.ray_samples)
            for cam in (self.cams if lines_of_sight else [])
        ]  # fmt: skip
        self.cells = np.floor((self.positions - self.origin[:2]) / self.voxel_size).astype(int)
        cam_ijk = np.floor((self.cams - self.origin) / self.voxel_size).astype(int)
        self.cam_voxel = [
            int(np.ravel_multi_index(tuple(v), self.shape))
            if all(0 <= v[a] < self.shape[a] for a in range(3)) else -1
            for v in cam_ijk
        ]  # fmt: skip
        self.free_voxels = int((~self.occ_flat).sum())
        self.scan = [self.scan_views(j) for j in range(len(self.cams))]

    def cover(self, pos: int, view: int) -> np.ndarray:
        """bool[N]: the voxel centres inside a look's frustum within the stereo range."""
        pan, tilt = self.angles[view]
        rel = self.all_centres - self.cams[pos]
        x, y, z = (rel @ camera_axes(self.yaw[pos], pan, tilt).T).T
        cfg = self.config
        near = np.sum(rel**2, axis=1) <= cfg.max_range_m**2
        return near & in_frustum(x, y, z, cfg.fov_h_rad, cfg.fov_v_rad)

    def seen_by(self, pos: int, view: int) -> np.ndarray:
        """bool[N]: the voxels a look maps: those it covers with a line of sight."""
        return self.sees[pos] & self.cover(pos, view)

    def near_field(self, pos: int) -> np.ndarray:
        d = np.linalg.norm(self.all_centres[:, :2] - self.positions[pos], axis=1)
        return (d <= self.config.near_field_m) & (self.all_centres[:, 2] < self.robot_height)

    def mark(self, known: np.ndarray, seen: np.ndarray) -> np.ndarray:
        known = known.copy()
        known[seen] = np.where(self.occ_flat[seen], OCCUPIED, FREE)
        return known

    def scan_views(self, pos: int) -> list[int]:
        """The primary scan from ``pos``: each view the one that covers the most voxels that
        neither the near field nor an earlier view covered (geometry alone)."""
        covered = self.near_field(pos)
        cover = [self.cover(pos, v) for v in range(len(self.angles))]
        views = []
        for _ in range(self.config.primary_scan_looks):
            gain = np.array([(c & ~covered).sum() for c in cover])
            if gain.max() == 0:
                break
            views.append(int(np.argmax(gain)))
            covered = covered | cover[views[-1]]
        return views

    def grow(self, known, region, visited) -> np.ndarray:
        r = float(self.params.viewing_radius_m)
        within = np.zeros(len(known), bool)
        seeds = region.copy()
        for j in visited:
            within |= np.linalg.norm(self.all_centres - self.cams[j], axis=1) <= r
            if self.cam_voxel[j] >= 0:
                seeds[self.cam_voxel[j]] = True
        passable = (known == FREE) & within
        grown = connected(passable.reshape(self.shape), seeds.reshape(self.shape))
        return grown.reshape(-1) | region  # a voxel relabelled occupied stays in

    def admit(self, p, p_out, old, new):
        was, now = old[self.adm_index], new[self.adm_index]
        n = len(self.adm_index)
        p0 = float(self.params.p_out)
        share = p_out / (n - was.sum() + p0 * n / (1.0 - p0))
        joining = now & ~was
        p = p.copy()
        p[joining] = share
        return p, p_out - share * joining.sum()

    def travel_from(self, known, pos) -> np.ndarray:
        """The known floor's shortest paths (m) from ``pos`` to each position."""
        grid = known.reshape(self.shape)
        first = max(0, int(math.floor(-self.origin[2] / self.voxel_size + 1e-9)))
        low = int(math.ceil((self.robot_height - self.origin[2]) / self.voxel_size))
        blocked = (grid[:, :, first:low] != FREE).any(axis=2)
        floor = ~inflate(blocked, self.robot_radius / self.voxel_size + 0.5)
        dist = dijkstra(floor, tuple(self.cells[pos]), self.voxel_size)
        return dist[self.cells[:, 0], self.cells[:, 1]]

    def where_to_move_known(self, p, pos, travel, known, visited) -> int:
        """As :meth:`ReferenceSearch.where_to_move` over the known floor's travel; -1: none
        reachable (``known``, the map, and ``visited``, the positions so far, unused here:
        :class:`ReferenceFrontier` reads them)."""
        prm = self.params
        score = self.union @ p
        if bool(prm.move_by_cost):
            score = score / (travel / float(prm.speed_m_per_s) + float(prm.look_time_s))
        score[~np.isfinite(travel)] = -np.inf
        score[pos] = -np.inf
        return first_best(score) if np.isfinite(score.max()) else -1

    def run_episode(self, start_position, target_index, target_yaw, detect_u) -> EpisodeOutcome:
        prm, cfg = self.params, self.config
        n_vox = len(self.occ_flat)
        pos = int(start_position)
        visited = [pos]
        known = self.mark(np.zeros(n_vox, np.uint8), self.near_field(pos))
        region = self.grow(known, np.zeros(n_vox, bool), visited)
        p, p_out = self.admit(np.zeros(len(self.centers)), 1.0, np.zeros(n_vox, bool), region)
        pan = tilt = 0.0
        time_s = distance = 0.0
        moves = scan_looks = 0
        views: list[int] = []
        positions: list[int] = []
        times: list[float] = []
        dists: list[float] = []
        found = just_moved = False
        while len(views) < cfg.max_actions:
            scanning = moves == 0 and scan_looks == len(views) and scan_looks < len(self.scan[pos])
            target = -1
            if not scanning and not just_moved and self.must_move(p, pos):
                travel = self.travel_from(known, pos)  # only where a move is considered
                target = self.where_to_move_known(p, pos, travel, known, visited)
            if target >= 0:  # a move: map the near field where the robot arrives
                distance += travel[target]
                time_s += travel[target] / float(prm.speed_m_per_s)
                pos, moves, just_moved = target, moves + 1, True
                visited.append(pos)
                known = self.mark(known, self.near_field(pos))
                grown = self.grow(known, region, visited)
                p, p_out = self.admit(p, p_out, region, grown)
                region = grown
                continue
            just_moved = False
            view = self.scan[pos][scan_looks] if scanning else self.where_to_look(p, pos, pan, tilt)
            scan_looks += scanning
            known = self.mark(known, self.seen_by(pos, view))
            grown = self.grow(known, region, visited)
            p, p_out = self.admit(p, p_out, region, grown)
            region = grown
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
            scan_looks=scan_looks,
            region_voxels=int(region.sum()),
            map_known_fraction=float((known == FREE).sum() / self.free_voxels),
            look_time_s=times,
            look_distance_m=dists,
        )  # fmt: skip


class ReferenceFrontier(ReferenceUnknownSearch):
    """The frontier policy (:class:`jaxsearch.policies.Frontier`): greedy's looks and move rule,
    moves to the reachable unvisited position with the largest share of the frontier
    (:meth:`shares`, against the visited ones; among equal shares the nearest, then the lowest
    index), greedy's position where none has a share."""

    def frontier(self, known) -> np.ndarray:
        """bool[N]: unknown voxels with a known free 6-neighbour (SciPy's dilation)."""
        from scipy import ndimage

        grid = known.reshape(self.shape)
        cross = ndimage.generate_binary_structure(3, 1)
        beside = ndimage.binary_dilation(grid == FREE, structure=cross)
        return ((grid == UNKNOWN) & beside).reshape(-1)

    def shares(self, known, competing) -> np.ndarray:
        """int[P]: each competing position's share of the frontier (see
        :func:`jaxsearch.map_frontier.frontier_shares`)."""
        d2 = np.sum((self.all_centres[None] - self.cams[:, None]) ** 2, axis=-1)  # P, N
        d2 = np.where(np.asarray(competing)[:, None], d2, np.inf)
        nearest = np.argmax(d2 <= d2.min(axis=0) + TIE_M2, axis=0)  # the first of the ties
        edge = self.frontier(known) & (d2 <= float(self.params.viewing_radius_m) ** 2)
        return np.array([(edge[j] & (nearest == j)).sum() if competing[j] else 0
                         for j in range(len(d2))])  # fmt: skip

    def where_to_move_known(self, p, pos, travel, known, visited) -> int:
        greedy = super().where_to_move_known(p, pos, travel, known, visited)
        seen = np.zeros(len(travel), bool)
        seen[list(visited)] = True
        fresh = np.isfinite(travel) & ~seen
        opening = self.shares(known, fresh | seen)
        most = opening[fresh].max() if fresh.any() else -1
        if most <= 0:
            return greedy
        return first_best(np.where(fresh & (opening == most), -travel, -np.inf))
