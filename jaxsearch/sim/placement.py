"""Study placement: where and how a person setting up a search study puts the target.

``StaticConfig.placement == "study"`` draws each episode's target from the sites of
:func:`study_sites`, built once per scene on the host from its voxel grids:

* **furniture tops**: the target cube rests on an obstacle (the lowest voxel of its column where
  the cube fits, with an occupied voxel under its centre), and the (2 r + 1)^2 voxels under the
  middle of its base (r = round(half edge / voxel) - 1, +-0.1 m for the 0.3 m cube at 50 mm)
  are all occupied: the cube stands on the surface, not on a corner of it;
* **the floor near walls and furniture**: the cube rests on the floor, nothing is above it in
  its column (not under a desk), an obstacle below the cube's top stands within
  ``study_wall_gap_m`` of its sides (horizontal centre distance <= half edge + gap), and the
  cube, at any yaw, is clear of the robot's disc at every candidate position (horizontal
  distance >= ``robot_radius_m`` + half the cube's diagonal): the robot never parks on it.

A draw picks the tops with probability ``study_top_share`` (the floor otherwise; all from one
class when the scene has no site of the other), a site uniformly within the class, and a yaw
uniform within ``study_yaw_spread_rad`` of the site's ``facing``: the direction from the site
to the mean of the candidate positions that have a line of sight to it (all positions when
none has), so that the coded front (+x of the target body) is turned towards the part of the
room the robot can see it from (0 when that mean lies within half a voxel of the site).  The
episode keeps the first of ``placement_tries`` such draws that the truth can detect
(:func:`jaxsearch.sim.draws.draw_episode`), as "findable" does.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.config import StaticConfig
from jaxsearch.errors import SceneError
from jaxsearch.grids import inflate
from jaxsearch.target import TARGET_EDGE_M
from jaxsearch.world import World, target_clearance

__all__ = ["StudySites", "study_pick", "study_sites"]


@dataclasses.dataclass(frozen=True)
class StudySites:
    """A scene's study sites, furniture tops first, then the floor.

    Attributes:
        index: i32[K] admissible-voxel indices of the sites (each one a voxel where the
            target cube fits).
        facing: f32[K] yaw (rad) from each site towards the room (see the module's doc).
        num_top: i32[] how many of the K sites are furniture tops (the first num_top).
    """

    index: jax.Array
    facing: jax.Array
    num_top: jax.Array

    @property
    def num_sites(self) -> int:
        return int(self.index.shape[0])


jax.tree_util.register_dataclass(
    StudySites, data_fields=["index", "facing", "num_top"], meta_fields=[]
)


def _grid_fits(world: World, fits: np.ndarray) -> np.ndarray:
    """bool[X, Y, Z]: ``fits`` (bool[A]) scattered onto the voxel grid."""
    grid = np.zeros(world.shape, bool)
    grid.reshape(-1)[np.asarray(world.admissible_index)[fits]] = True
    return grid


def study_sites(world: World, config: StaticConfig, fits: np.ndarray | None = None) -> StudySites:
    """The study sites of ``world`` (module doc) among the voxels ``fits`` (bool[A]; default
    where the target cube fits, :func:`jaxsearch.world.target_clearance`).  Host NumPy, once
    per scene; raises SceneError when the scene has no site at all."""
    occ = np.asarray(world.occupancy)
    vs = float(world.voxel_size)
    half = TARGET_EDGE_M / 2
    if fits is None:
        fits = target_clearance(world, half)
    fits = np.asarray(fits, bool)
    grid = _grid_fits(world, fits)
    ai, aj, ak = np.unravel_index(np.asarray(world.admissible_index), occ.shape)
    below_fits = np.where(ak > 0, grid[ai, aj, np.maximum(ak - 1, 0)], False)
    rests = fits & ~below_fits
    # the highest occupied voxel under each voxel in its column (-1: none, the floor)
    z = np.arange(occ.shape[2])
    occ_z = np.where(occ, z, -1)
    highest = np.maximum.accumulate(occ_z, axis=2)
    support = np.where(ak > 0, highest[ai, aj, np.maximum(ak - 1, 0)], -1)
    origin_z = float(np.asarray(world.origin)[2])
    on_obstacle = (support >= 0) & (origin_z + (support + 1) * vs > 1e-9)
    # the middle of the base stands on the surface
    r = max(int(round(half / vs)) - 1, 0)
    padded = np.pad(occ, ((r, r), (r, r), (0, 0)))
    base = np.ones(len(ai), bool)
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            base &= padded[ai + r + dx, aj + r + dy, np.maximum(support, 0)]
    top = rests & on_obstacle & base
    # floor sites: nothing above in the column, an obstacle near the sides
    above = np.flip(np.maximum.accumulate(np.flip(occ, 2), axis=2), 2)  # occupied at or above
    clear_above = ~np.where(ak + 1 < occ.shape[2], above[ai, aj, np.minimum(ak + 1, z[-1])], False)
    cube_top_k = int(math.floor((half * 2 - origin_z) / vs))  # voxels up to the cube's top
    low = occ[:, :, : max(cube_top_k, 1)].any(axis=2)
    near = inflate(low, (half + config.study_wall_gap_m) / vs)
    centres = np.asarray(world.admissible_centers, np.float64)[:, :2]
    pos = np.asarray(world.positions, np.float64)
    parked = np.sqrt(((centres[:, None, :] - pos[None, :, :]) ** 2).sum(-1)).min(axis=1)
    off_robot = parked >= config.robot_radius_m + half * math.sqrt(2.0)
    floor = rests & ~on_obstacle & clear_above & near[ai, aj] & off_robot
    facing = _facing(world)
    order = np.concatenate([np.flatnonzero(top), np.flatnonzero(floor)])
    if order.size == 0:
        raise SceneError(
            f"scene {world.name!r}: no study site (no furniture top or floor spot near a wall "
            "where the target fits)"
        )
    return StudySites(
        index=jnp.asarray(order, jnp.int32),
        facing=jnp.asarray(facing[order], jnp.float32),
        num_top=jnp.asarray(int(top.sum()), jnp.int32),
    )


def _facing(world: World) -> np.ndarray:
    """f64[A]: yaw from each admissible voxel towards the mean of the positions that see it."""
    pos = np.asarray(world.positions, np.float64)
    vis = np.asarray(world.visible)
    seen = vis.sum(axis=0)
    mean = np.where(
        seen[:, None] > 0,
        (vis.T.astype(np.float64) @ pos) / np.maximum(seen, 1)[:, None],
        pos.mean(axis=0)[None, :],
    )
    d = mean - np.asarray(world.admissible_centers, np.float64)[:, :2]
    at_site = np.hypot(d[:, 0], d[:, 1]) < world.voxel_size / 2
    return np.where(at_site, 0.0, np.arctan2(d[:, 1], d[:, 0]))


def study_pick(
    sites: StudySites,
    top_share: float,
    spread_rad: float,
    u_class: jax.Array,
    u_site: jax.Array,
    u_yaw: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """(admissible index i32[...], yaw f32[...] in [-pi, pi)) of study draws from uniforms in
    [0, 1) of any one shape: the tops when ``u_class < top_share`` (or the scene has no floor
    site; the floor when it has no top), site ``floor(u_site * n)`` of the class's n, and yaw
    ``facing + (2 u_yaw - 1) spread_rad``."""
    num = sites.index.shape[0]
    n_top = sites.num_top
    n_floor = num - n_top
    top = ((u_class < top_share) & (n_top > 0)) | (n_floor == 0)
    n = jnp.where(top, n_top, n_floor)
    j = jnp.minimum(jnp.floor(u_site * n.astype(jnp.float32)).astype(jnp.int32), n - 1)
    s = jnp.where(top, j, n_top + j)
    yaw = sites.facing[s] + (2.0 * u_yaw - 1.0) * jnp.float32(spread_rad)
    yaw = jnp.mod(yaw + jnp.pi, 2 * jnp.pi) - jnp.pi
    return sites.index[s], yaw.astype(jnp.float32)
