"""Where the robot may go with unknown boundaries: the floor it knows and the travel over it.

A floor cell is known when the robot's disc there (radius ``robot_radius_m`` plus half a voxel,
from the floor up to ``robot_height_m``) is wholly known free in the map, as
:func:`jaxsearch.grids.floor_map` judges the true floor; travel is the shortest 8-connected
path over that floor (:func:`jaxsearch.world.geodesic_distance_field`), infinite where the
known floor does not reach.  Pure and traceable; :mod:`jaxsearch.boundaries` uses it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxsearch.known_map import FREE
from jaxsearch.world import World, geodesic_distance_field

__all__ = ["known_floor", "known_travel", "position_cells", "travel_row"]


def _built(world: World, name: str):
    return dict(world.built_with)[name]


def _inflate(blocked: jax.Array, radius_cells: float) -> jax.Array:
    """:func:`jaxsearch.grids.inflate` for a traced bool[X, Y]: the cells within
    ``radius_cells`` (centre to centre) of a blocked cell."""
    r = int(math.floor(radius_cells))
    nx, ny = blocked.shape
    padded = jnp.pad(blocked, r)
    out = blocked
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            if dx * dx + dy * dy <= radius_cells**2 and (dx or dy):
                out = out | jax.lax.slice(padded, (r - dx, r - dy), (r - dx + nx, r - dy + ny))
    return out


def known_floor(known: jax.Array, world: World) -> jax.Array:
    """bool[X, Y]: the floor cells where the robot's centre may stand by the map ``known``
    (u8[N]): every voxel from the floor to ``robot_height_m`` within the robot's radius plus
    half a voxel is known free (:func:`jaxsearch.grids.floor_map` on the known map)."""
    nx, ny, nz = world.shape
    vs = world.voxel_size
    oz = world.origin[2]
    layer = jnp.arange(nz)
    first = jnp.maximum(0, jnp.floor(-oz / vs + 1e-9).astype(jnp.int32))
    low = jnp.ceil((_built(world, "robot_height_m") - oz) / vs).astype(jnp.int32)
    body = (layer >= first) & (layer < low)
    grid = known.reshape(world.shape)
    blocked = jnp.any(body & (grid != FREE), axis=2)
    return ~_inflate(blocked, _built(world, "robot_radius_m") / vs + 0.5)


def position_cells(world: World) -> jax.Array:
    """i32[P, 2]: the floor cell of each candidate position."""
    return jnp.floor((world.positions - world.origin[:2]) / world.voxel_size).astype(jnp.int32)


def travel_row(state, world: World) -> jax.Array:
    """f32[P]: the travel (m) from an episode's position (unbatched ``state``) to each
    position: over the known floor with unknown boundaries (``known_travel_m``; inf:
    unreachable), else over the true free floor (``World.travel_distance_m``)."""
    if state.known_travel_m.shape[-1]:
        return state.known_travel_m
    return world.travel_distance_m[state.position]


def known_travel(known: jax.Array, world: World, position) -> jax.Array:
    """f32[P]: the shortest path (m) from ``position`` (i32[]) to each position over
    :func:`known_floor` (8-connected, as ``World.travel_distance_m`` over the true floor);
    +inf where the known floor does not reach."""
    cells = position_cells(world)
    floor = known_floor(known, world)
    field = geodesic_distance_field(floor, cells[position][None], world.voxel_size)
    return field[0][cells[:, 0], cells[:, 1]]
