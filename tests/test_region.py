"""The unknown-boundary search region (jaxsearch.region): the viewing sphere and the flood fill
through free space, against the NumPy breadth-first search, and its invariants."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import region
from jaxsearch.reference import region as ref_region

SHAPE = (11, 9, 6)
VOXEL = 0.1
ORIGIN = np.array([-0.3, 0.2, 0.0], np.float32)


@pytest.fixture
def rng(fresh_seed):
    return np.random.default_rng(fresh_seed)


def _camera(rng):
    """A camera inside the grid (m)."""
    return (ORIGIN + rng.uniform(0.05, 0.95, 3) * np.array(SHAPE) * VOXEL).astype(np.float32)


def test_flood_fill_equals_the_breadth_first_search(rng):
    """In one packed word a column (6 voxels) and across words (70 voxels: three words, the
    last partly used; runs that cross a word's edge, seeds at either end of a run)."""
    for shape in (SHAPE, (5, 4, 70)):
        for density in (0.45, 0.6, 0.8, 0.95):
            passable = rng.random(shape) < density
            seeds = rng.random(shape) < 0.01
            got = np.asarray(region.flood_fill(jnp.asarray(passable), jnp.asarray(seeds)))
            np.testing.assert_array_equal(got, ref_region.flood_fill(passable, seeds))
    column = np.zeros((1, 1, 70), bool)
    column[0, 0, 20:50] = True  # one run across the first word's edge, seeded at its top
    seeds = np.zeros_like(column)
    seeds[0, 0, 49] = True
    got = np.asarray(region.flood_fill(jnp.asarray(column), jnp.asarray(seeds)))
    np.testing.assert_array_equal(got, column)


def test_a_vmapped_flood_fill_fills_each_grid_as_alone(rng):
    """Vmapped (the batch rule: one loop for the batch, until no grid changes), each grid gets
    the breadth-first search's fill, with grids that converge after different numbers of
    steps, one with no seed, the passable space shared by the batch or not, and under jit and a
    nested vmap."""
    shape = (9, 7, 40)  # two words a column
    passable = rng.random((4, *shape)) < 0.7
    seeds = rng.random((4, *shape)) < 0.002
    seeds[0] = False  # nothing to grow
    seeds[1, 4, 3, 20] = True
    want = np.stack([ref_region.flood_fill(a, b) for a, b in zip(passable, seeds, strict=True)])
    fill = jax.jit(jax.vmap(region.flood_fill))
    np.testing.assert_array_equal(np.asarray(fill(passable, seeds)), want)
    shared = jax.vmap(region.flood_fill, in_axes=(None, 0))(passable[2], seeds)
    want_shared = np.stack([ref_region.flood_fill(passable[2], b) for b in seeds])
    np.testing.assert_array_equal(np.asarray(shared), want_shared)
    nested = jax.vmap(jax.vmap(region.flood_fill))(passable.reshape(2, 2, *shape),
                                                   seeds.reshape(2, 2, *shape))  # fmt: skip
    np.testing.assert_array_equal(np.asarray(nested).reshape(want.shape), want)


def test_packing_is_lossless(rng):
    for shape in ((3, 2, 1), (3, 2, 32), (2, 3, 33), (4, 1, 70)):
        mask = rng.random(shape) < 0.5
        packed = region.pack_z(jnp.asarray(mask))
        assert packed.dtype == jnp.uint32 and packed.shape == (*shape[:2], -(-shape[2] // 32))
        np.testing.assert_array_equal(np.asarray(region.unpack_z(packed, shape[2])), mask)


def test_viewing_region_equals_the_reference_and_stays_in_the_sphere_and_free_space(rng):
    for _ in range(4):
        passable = rng.random(SHAPE) < 0.7
        cam, radius = _camera(rng), float(rng.uniform(0.15, 0.8))
        got = np.asarray(region.viewing_region(jnp.asarray(passable), ORIGIN, VOXEL, cam, radius))
        want = ref_region.viewing_region(passable, ORIGIN, VOXEL, cam, radius)
        np.testing.assert_array_equal(got, want)
        sphere = ref_region.sphere_mask(SHAPE, ORIGIN, VOXEL, cam, radius)
        assert not (got & ~(sphere & passable)).any()  # never outside the sphere or free space
        more = passable | (rng.random(SHAPE) < 0.2)  # more free space: the region only grows
        grown = np.asarray(region.viewing_region(jnp.asarray(more), ORIGIN, VOXEL, cam, radius))
        assert not (got & ~grown).any()


def test_a_closed_wall_stops_the_region_until_its_door_is_open():
    """A wall across the grid at x index 5: with the door shut nothing behind it joins the
    region, however large the sphere; with a door open the voxels behind join through it."""
    free = np.ones(SHAPE, bool)
    free[5] = False  # the wall
    cam = ORIGIN + np.array([0.25, 0.45, 0.25], np.float32)  # voxel (2, 4, 2), before the wall
    shut = np.asarray(region.viewing_region(jnp.asarray(free), ORIGIN, VOXEL, cam, 5.0))
    assert shut[:5].all() and not shut[5:].any()
    door = free.copy()
    door[5, 3:5, 0:3] = True  # a doorway two voxels wide, three high
    open_ = np.asarray(region.viewing_region(jnp.asarray(door), ORIGIN, VOXEL, cam, 5.0))
    assert open_[6:].all() and open_[5, 3:5, 0:3].all() and not open_[5, :3].any()
    near = np.asarray(region.viewing_region(jnp.asarray(door), ORIGIN, VOXEL, cam, 0.25))
    assert not near[5:].any()  # a sphere that does not reach the door keeps to its side


def test_a_camera_in_an_obstacle_or_outside_the_grid_sees_no_region():
    free = np.ones(SHAPE, bool)
    cam = ORIGIN + np.array([0.25, 0.45, 0.25], np.float32)
    blocked = free.copy()
    blocked[2, 4, 2] = False
    assert not region.viewing_region(jnp.asarray(blocked), ORIGIN, VOXEL, cam, 1.0).any()
    away = ORIGIN - 1.0
    assert not region.viewing_region(jnp.asarray(free), ORIGIN, VOXEL, away, 5.0).any()
    assert not ref_region.viewing_region(free, ORIGIN, VOXEL, away, 5.0).any()


def test_regions_batch_under_vmap_and_compile_once(rng):
    """Episodes batch: a vmapped call over cameras equals one call each, and new cameras and
    grids of the same shape reuse the compiled program."""
    fn = jax.jit(jax.vmap(region.viewing_region, in_axes=(0, None, None, 0, 0)), static_argnums=2)
    passable = rng.random((3, *SHAPE)) < 0.7
    cams = np.stack([_camera(rng) for _ in range(3)])
    radii = rng.uniform(0.2, 0.8, 3).astype(np.float32)
    batch = np.asarray(fn(jnp.asarray(passable), ORIGIN, VOXEL, cams, radii))
    for i in range(3):
        one = ref_region.viewing_region(passable[i], ORIGIN, VOXEL, cams[i], float(radii[i]))
        np.testing.assert_array_equal(batch[i], one)
    fn(jnp.asarray(rng.random((3, *SHAPE)) < 0.5), ORIGIN, VOXEL, cams[::-1], radii)
    assert fn._cache_size() == 1
