import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from jaxsearch import geometry, reference, sensor
from jaxsearch.config import DetectionProfile

angle = st.floats(-math.pi, math.pi)
FOV_H, FOV_V = math.radians(66), math.radians(50)


@given(yaw=angle, pan=angle, tilt=st.floats(-1.5, 1.5))
def test_camera_axes_orthonormal_right_handed_and_match_reference(yaw, pan, tilt):
    axes = np.asarray(geometry.camera_axes(jnp.float32(yaw), jnp.float32(pan), jnp.float32(tilt)))
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-5)
    # right x up = -forward for (x right, y up, z forward) with z into the scene
    np.testing.assert_allclose(np.cross(axes[0], axes[1]), -axes[2], atol=1e-5)
    np.testing.assert_allclose(axes, reference.camera_axes(yaw, pan, tilt), atol=1e-5)


def test_camera_axes_hand_values():
    axes = np.asarray(geometry.camera_axes(0.0, math.pi / 2, 0.0))  # looking along +y
    np.testing.assert_allclose(axes[2], [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(axes[0], [1, 0, 0], atol=1e-7)  # right is +x
    axes = np.asarray(geometry.camera_axes(0.0, 0.0, math.pi / 6))  # tilted up 30 deg
    np.testing.assert_allclose(axes[2], [math.cos(math.pi / 6), 0, 0.5], atol=1e-7)
    np.testing.assert_allclose(axes[1], [-0.5, 0, math.cos(math.pi / 6)], atol=1e-7)


def test_exact_pinhole_frustum_on_hand_points():
    t = math.tan(FOV_H / 2)
    tv = math.tan(FOV_V / 2)
    pts = np.array(
        [
            [0, 0, 1],  # on axis
            [t * 2 * 0.999, 0, 2],  # just inside the right edge
            [t * 2 * 1.001, 0, 2],  # just outside
            [0, -tv * 3 * 0.999, 3],  # just inside the bottom edge
            [0, tv * 3 * 1.001, 3],  # just outside the top
            [0, 0, -1],  # behind
            [t * 0.99, tv * 0.99, 1],  # inside corner
            [t * 0.99, tv * 1.01, 1],  # outside corner
        ],
        np.float32,
    )
    got = np.asarray(geometry.in_frustum(jnp.asarray(pts), FOV_H, FOV_V))
    assert got.tolist() == [True, True, False, True, False, False, True, False]


def random_scene(rng, shape=(24, 20, 10)):
    occ = rng.random(shape) < 0.08
    return occ


def occluding_view(rng, occ, origin, vs, tries=50):
    """A camera in free space and 500 free target voxels of which the reference sees 5-95 %.

    A random camera can be boxed in by its neighbours (a few % visible) or stand in a clearing;
    such draws test little, so they are redrawn. The choice uses the reference alone, so the
    comparison with JAX below can still fail.
    """
    free = np.argwhere(~occ)
    for _ in range(tries):
        cam = origin + (free[rng.integers(len(free))] + rng.uniform(0.2, 0.8, 3)) * vs
        tgt = origin + (free[rng.choice(len(free), 500)] + 0.5) * vs
        want = reference.line_of_sight(occ, origin, vs, cam, tgt, 80)
        if 0.05 < want.mean() < 0.95:
            return cam, tgt, want
    raise AssertionError(f"no occluding view in {tries} draws")


def test_line_of_sight_matches_reference_on_random_scenes(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    vs = 0.1
    origin = np.array([-0.3, 0.2, 0.0])
    for _ in range(3):
        occ = random_scene(rng)
        cam, tgt, want = occluding_view(rng, occ, origin, vs)
        got = np.asarray(
            geometry.line_of_sight(
                jnp.asarray(occ),
                jnp.asarray(origin, jnp.float32),
                vs,
                jnp.asarray(cam, jnp.float32),
                jnp.asarray(tgt, jnp.float32),
                80,
            )
        )
        assert (got != want).mean() < 0.01  # float32 vs float64 at voxel faces only


def wall_scene(with_wall: bool):
    vs = 0.1
    occ = np.zeros((40, 10, 20), bool)
    if with_wall:
        occ[20, :, :] = True  # a wall at x in [2.0, 2.1)
    return jnp.asarray(occ), jnp.zeros(3, jnp.float32), vs


def test_wall_between_camera_and_voxel_gives_zero_detection():
    cam = jnp.array([0.55, 0.55, 0.75], jnp.float32)
    target = jnp.array([[2.95, 0.55, 0.75]], jnp.float32)  # 2.4 m straight ahead
    axes = geometry.camera_axes(0.0, 0.0, 0.0)
    coords = geometry.camera_coordinates(target, cam, axes)
    prof = DetectionProfile()
    bs = {}
    for wall in (False, True):
        occ, origin, vs = wall_scene(wall)
        vis = geometry.line_of_sight(occ, origin, vs, cam, target, 100)
        rise = target[:, 2] - cam[2]
        bs[wall] = float(sensor.detection_probability(coords, vis, prof, FOV_H, FOV_V, rise)[0])
    assert bs[False] > 0.3
    assert bs[True] == 0.0


def test_transmittance_tends_to_hard_occlusion_and_has_gradients():
    cam = jnp.array([0.55, 0.55, 0.75], jnp.float32)
    targets = jnp.array([[2.95, 0.55, 0.75], [1.65, 0.55, 0.75], [2.95, 0.55, 0.35]], jnp.float32)
    for wall in (False, True):
        occ, origin, vs = wall_scene(wall)
        hard = np.asarray(geometry.line_of_sight(occ, origin, vs, cam, targets, 100))
        soft = np.asarray(geometry.transmittance(occ, origin, vs, cam, targets, 100, 200.0))
        np.testing.assert_allclose(soft, hard.astype(np.float32), atol=1e-3)
    occ, origin, vs = wall_scene(True)
    grad = jax.grad(
        lambda c: jnp.sum(geometry.transmittance(occ, origin, vs, c, targets[0:1], 60, 2.0))
    )(cam)
    assert np.all(np.isfinite(np.asarray(grad))) and np.any(np.asarray(grad) != 0)
