"""What a look shows of the occupancy (jaxsearch.known_map): against the NumPy oracle, a wall
that hides what is behind it, and its invariants."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import geometry, known_map
from jaxsearch.reference import known_map as ref_map

SHAPE = (12, 10, 6)
VOXEL = 0.1
ORIGIN = np.array([-0.3, 0.2, 0.0], np.float32)
FOV_H, FOV_V = math.radians(66.0), math.radians(50.0)


@pytest.fixture
def rng(fresh_seed):
    return np.random.default_rng(fresh_seed)


def _look(rng):
    cam = (ORIGIN + rng.uniform(0.1, 0.9, 3) * np.array(SHAPE) * VOXEL).astype(np.float32)
    yaw, tilt = rng.uniform(-math.pi, math.pi), rng.uniform(-0.4, 0.4)
    axes = np.asarray(geometry.camera_axes(jnp.float32(yaw), 0.0, jnp.float32(tilt)))
    return cam, axes


def _reveals(occ, cam, axes, max_range=1.0, samples=40, chunk=128):
    free, hit = known_map.look_reveals(
        jnp.asarray(occ), ORIGIN, VOXEL, cam, axes, FOV_H, FOV_V, max_range, samples, chunk
    )
    return np.asarray(free), np.asarray(hit)


def test_a_look_reveals_what_the_numpy_oracle_says(rng):
    """Random grids and looks: the same voxels seen free and seen occupied as the oracle (a ray
    sample on a voxel face may round either way in float32 and float64: at most 2 differ), and
    the invariants: free ones are free, occupied ones occupied, all inside frustum and range."""
    for _ in range(4):
        occ = rng.random(SHAPE) < 0.08
        cam, axes = _look(rng)
        free, hit = _reveals(occ, cam, axes)
        want_free, want_hit = ref_map.look_reveals(
            occ, ORIGIN, VOXEL, cam, axes, FOV_H, FOV_V, 1.0, 40
        )
        assert (free != want_free).sum() + (hit != want_hit).sum() <= 2
        assert not (free & occ).any() and not (hit & ~occ).any()
        centres = np.asarray(geometry.voxel_centres(SHAPE, ORIGIN, VOXEL)).reshape(*SHAPE, 3)
        coords = (centres - cam) @ axes.T
        seen = free | hit
        assert (coords[seen][:, 2] > 0).all()
        assert (np.linalg.norm(centres[seen] - cam, axis=-1) <= 1.0 + 1e-5).all()


def test_a_wall_is_seen_and_hides_what_is_behind_it():
    """A camera looking along +x at a wall 0.4 m ahead: the wall's voxels in view are seen
    occupied, the free voxels before it seen free, nothing behind it is seen."""
    occ = np.zeros(SHAPE, bool)
    occ[7] = True  # the wall: voxels with x index 7
    cam = ORIGIN + np.array([0.35, 0.55, 0.35], np.float32)  # voxel (3, 5, 3)
    axes = np.asarray(geometry.camera_axes(jnp.float32(0.0), 0.0, jnp.float32(0.0)))
    free, hit = _reveals(occ, cam, axes, max_range=2.0, samples=80)
    assert hit[7, 5, 3] and hit[7].sum() >= 9  # the wall straight ahead and around it
    assert free[4:7, 5, 3].all()  # the free voxels between camera and wall
    assert not free[8:].any() and not hit[8:].any()  # behind the wall: unseen
    assert not (free | hit)[:3].any()  # behind the camera: unseen


def test_looks_batch_under_vmap_and_the_chunk_does_not_change_them(rng):
    occ = jnp.asarray(rng.random(SHAPE) < 0.08)
    looks = [_look(rng) for _ in range(3)]
    cams = jnp.asarray(np.stack([c for c, _ in looks]))
    axes = jnp.asarray(np.stack([a for _, a in looks]))

    def one(c, a):
        return known_map.look_reveals(occ, ORIGIN, VOXEL, c, a, FOV_H, FOV_V, 1.0, 40, 256)

    fn = jax.jit(jax.vmap(one))
    free, hit = fn(cams, axes)
    for i, (c, a) in enumerate(looks):
        f1, h1 = _reveals(np.asarray(occ), c, a, chunk=64)
        np.testing.assert_array_equal(np.asarray(free[i]), f1)
        np.testing.assert_array_equal(np.asarray(hit[i]), h1)
    fn(cams[::-1], axes[::-1])
    assert fn._cache_size() == 1
