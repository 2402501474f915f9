"""The search region of unknown-boundary search (the paper's section V; issue 25): the voxels of
a viewing sphere that free space connects to the camera.

The robot does not know the region's exterior boundaries.  Its region starts as the viewing
sphere of its first position and grows by the sphere of each position it visits, but never past
an obstacle: a voxel joins only when a 6-connected path of passable voxels inside the sphere
links it to the camera's voxel (walls are not crossed; a door must be seen open).  These are
the region's two pure rules, for one grid of static shape bool[X, Y, Z]; which voxels count as
passable (those the robot's map knows to be free) is the caller's.  Batched with ``vmap`` over
episodes like every other per-episode array.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsearch import geometry

__all__ = ["flood_fill", "pack_z", "sphere_mask", "unpack_z", "viewing_region"]


def sphere_mask(
    shape: tuple[int, int, int],
    origin: jax.Array,
    voxel_size: float,
    centre: jax.Array,
    radius_m: float | jax.Array,
) -> jax.Array:
    """bool[X, Y, Z]: the voxels whose centres lie within ``radius_m`` (m) of ``centre``
    (f32[3], m) in a grid of ``shape`` whose voxel (0, 0, 0) has its outer corner at ``origin``
    (f32[3], m) and whose voxels have edge ``voxel_size`` (m)."""
    centres = geometry.voxel_centres(shape, origin, voxel_size)
    d2 = jnp.sum((centres - jnp.asarray(centre, jnp.float32)) ** 2, axis=-1).reshape(shape)
    return d2 <= jnp.asarray(radius_m, jnp.float32) ** 2


BITS = 32
"""Voxels per packed word: a column's z voxels, 32 to a uint32 (:func:`pack_z`)."""


def pack_z(mask: jax.Array) -> jax.Array:
    """u32[X, Y, W]: ``mask`` bool[X, Y, Z] with each column's voxels packed along z, W =
    ceil(Z / 32) words, voxel z at bit z % 32 of word z // 32 (bits past Z are 0)."""
    nx, ny, nz = mask.shape
    words = -(-nz // BITS)
    padded = jnp.pad(mask, ((0, 0), (0, 0), (0, words * BITS - nz)))
    bits = padded.reshape(nx, ny, words, BITS).astype(jnp.uint32)
    return jnp.sum(bits << jnp.arange(BITS, dtype=jnp.uint32), axis=-1, dtype=jnp.uint32)


def unpack_z(packed: jax.Array, nz: int) -> jax.Array:
    """bool[X, Y, Z]: the inverse of :func:`pack_z` for ``nz`` (static) voxels a column."""
    nx, ny, words = packed.shape
    bits = (packed[..., None] >> jnp.arange(BITS, dtype=jnp.uint32)) & jnp.uint32(1)
    return bits.reshape(nx, ny, words * BITS)[..., :nz].astype(bool)


def _shift(a: jax.Array, axis: int, step: int) -> jax.Array:
    """``a`` moved by ``step`` (+1 or -1) cells along ``axis`` (negative: from the end), zeros
    coming in."""
    axis = axis % a.ndim
    n = a.shape[axis]
    pad = [(0, 0)] * a.ndim
    pad[axis] = (1, 0) if step > 0 else (0, 1)
    start = 0 if step > 0 else 1
    return jax.lax.slice_in_dim(jnp.pad(a, pad), start, start + n, axis=axis)


def _grow_packed(filled: jax.Array, passable: jax.Array) -> jax.Array:
    """One step of the fill on packed columns (u32[..., X, Y, W] each, any leading axes):
    ``filled`` and its 6 face neighbours within ``passable``, and in the same step every
    passable voxel above a filled one in the same run of its word (an addition carries a seed's
    bit up through the run)."""
    one = jnp.uint32(1)
    out = filled
    for axis in (-3, -2):
        out = out | _shift(filled, axis, 1) | _shift(filled, axis, -1)
    up = (filled << one) | (_shift(filled, -1, 1) >> jnp.uint32(BITS - 1))
    down = (filled >> one) | (_shift(filled, -1, -1) << jnp.uint32(BITS - 1))
    out = (out | up | down) & passable
    runs = ((out + passable) ^ passable) & passable  # up through each run a seed is in
    return out | runs


def flood_fill(passable: jax.Array, seeds: jax.Array) -> jax.Array:
    """bool[X, Y, Z]: the voxels of ``passable`` that a 6-connected path of ``passable`` voxels
    links to a voxel of ``seeds & passable`` (bool[X, Y, Z] each).  Grows a face step at a time
    (and up a column's run of passable voxels at once) until nothing changes, on columns packed
    32 voxels to a word (:func:`pack_z`): a ``lax.while_loop`` of about as many steps as the
    longest path, no host round trip; jit- and vmap-safe (vmapped, a batch fills in one loop:
    :func:`_fill_packed`)."""
    passable = jnp.asarray(passable, bool)
    nz = passable.shape[2]
    free = pack_z(passable)
    return unpack_z(_fill_packed(free, pack_z(jnp.asarray(seeds, bool)) & free), nz)


def _fill_to_fixed_point(free: jax.Array, start: jax.Array) -> jax.Array:
    """u32[..., X, Y, W]: ``start`` grown within ``free`` (packed, the same shape, any leading
    axes) until no grid of them changes.

    A trip grows twice and tests the second growth: a fixed point grows into itself, so the
    extra growth at the end changes nothing.  On an H100 (office, 50 mm, 1024 episodes) a loop
    of one growth a trip also copied its carry every trip (7.6 of its 20.9 ms); two a trip run
    without the copy, 12.3 ms (``benchmarks/h100-2026-12-22-profile-unknown-fill.md``)."""

    def body(carry):
        filled, _ = carry
        once = _grow_packed(filled, free)
        twice = _grow_packed(once, free)
        return twice, jnp.any(twice != once)

    return jax.lax.while_loop(lambda c: c[1], body, (start, jnp.any(start != 0)))[0]


@jax.custom_batching.custom_vmap
def _fill_packed(free: jax.Array, start: jax.Array) -> jax.Array:
    """The fill of one grid on packed columns (u32[X, Y, W] each): :func:`_fill_to_fixed_point`.

    Vmapped over episodes, a plain ``vmap`` of the loop would give each trip a per-episode
    predicate, so every trip would also select each episode's carry by whether it had
    converged.  The batch rule instead grows the whole batch in one loop that runs until no
    episode changes: a converged fill is a fixed point of the growth, so the extra trips leave
    it as it is, and every episode gets the fill it gets alone."""
    return _fill_to_fixed_point(free, start)


@_fill_packed.def_vmap
def _fill_packed_batch(axis_size: int, in_batched, free: jax.Array, start: jax.Array):
    free_b, start_b = in_batched
    if not free_b:
        free = jnp.broadcast_to(free, (axis_size, *free.shape))
    if not start_b:
        start = jnp.broadcast_to(start, (axis_size, *start.shape))
    return _fill_to_fixed_point(free, start), True


def viewing_region(
    passable: jax.Array,
    origin: jax.Array,
    voxel_size: float,
    camera: jax.Array,
    radius_m: float | jax.Array,
) -> jax.Array:
    """bool[X, Y, Z]: the viewing sphere of a camera at ``camera`` (f32[3], m) of radius
    ``radius_m``, kept to the voxels that passable voxels inside the sphere connect to the
    camera's own voxel (``passable``: bool[X, Y, Z]).  Empty when the camera's voxel is not
    passable or lies outside the grid."""
    shape = passable.shape
    inside = sphere_mask(shape, origin, voxel_size, camera, radius_m)
    idx = geometry.point_to_voxel(jnp.asarray(camera, jnp.float32), origin, voxel_size)
    in_grid = jnp.all((idx >= 0) & (idx < jnp.asarray(shape)))
    idx = jnp.clip(idx, 0, jnp.asarray(shape) - 1)
    seed = jnp.zeros(shape, bool).at[idx[0], idx[1], idx[2]].set(in_grid)
    return flood_fill(passable & inside, seed)
