"""The map's frontier (unknown voxels beside known free space) and each position's share of it:
the move score of the frontier policy (:class:`jaxsearch.policies.Frontier`) in search with
unknown boundaries (:mod:`jaxsearch.boundaries`: the map u8[N], 0 unknown, 1 free, 2
occupied)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch.boundaries import FREE, UNKNOWN, camera_d2
from jaxsearch.config import Params
from jaxsearch.world import World

__all__ = ["TIE_M2", "frontier", "frontier_shares"]

TIE_M2 = 1e-4
"""Squared distances (m^2) this close are equal in :func:`frontier_shares` (float32's error
at 5 m is about 1e-5 m^2; on a lattice of positions and voxels, unequal ones differ by more
than 1e-3 m^2)."""


def frontier(known: jax.Array, world: World) -> jax.Array:
    """bool[N]: the map's frontier: the unknown voxels of ``known`` (u8[N]) with a known free
    6-neighbour, where a look can extend the known free space (unknown voxels behind a known
    wall or inside one are not on it)."""
    grid = known.reshape(world.shape)
    free = jnp.pad(grid == FREE, 1)
    nx, ny, nz = world.shape
    near = jnp.zeros(world.shape, bool)
    for axis in range(3):
        for step in (-1, 1):
            start = [1, 1, 1]
            start[axis] += step
            near = near | jax.lax.slice(free, start, [start[0] + nx, start[1] + ny, start[2] + nz])
    return ((grid == UNKNOWN) & near).reshape(-1)


def frontier_shares(
    known: jax.Array, competing: jax.Array, world: World, params: Params
) -> jax.Array:
    """i32[P]: each ``competing`` position's (bool[P]) share of the map's :func:`frontier`
    (``known`` u8[N]): the frontier voxels inside its viewing sphere to which its camera is the
    nearest of the competing positions' cameras (ties, squared distances within ``TIE_M2``:
    the lowest index; a position lattice puts whole planes of voxels midway); 0 for the
    others.
    The frontier policy's move score: with the visited positions competing, a voxel that a
    visited position failed to open stays theirs, and in a room that one viewing sphere covers
    the frontier still divides by where it lies."""
    d2 = jnp.where(competing[:, None], camera_d2(world), jnp.inf)
    nearest = jnp.argmax(d2 <= jnp.min(d2, axis=0) + TIE_M2, axis=0)  # N: the first of the ties
    mine = (nearest[None] == jnp.arange(d2.shape[0])[:, None]) & competing[:, None]
    inside = d2 <= jnp.asarray(params.viewing_radius_m, jnp.float32) ** 2
    edge = frontier(known, world)
    return jnp.sum(mine & inside & edge[None], axis=1, dtype=jnp.int32)
