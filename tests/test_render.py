import math

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import geometry
from jaxsearch.cli import main
from jaxsearch.render import Renderer, pixel_rays
from jaxsearch.scenes import scene_from_xml
from jaxsearch.scenes.mjcf import Geom, signed_distance
from jaxsearch.scenes.robot import RobotKinematics

BOXES = """
<mujoco>
  <asset><material name="m" rgba="0.6 0.6 0.6 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="4 4 0.1" pos="2 2 0" material="m"/>
    <geom name="wall1" type="box" size="0.05 2 1" pos="0.05 2 1" material="m"/>
    <geom name="wall2" type="box" size="0.05 2 1" pos="3.95 2 1" material="m"/>
    <geom name="wall3" type="box" size="2 0.05 1" pos="2 0.05 1" material="m"/>
    <geom name="wall4" type="box" size="2 0.05 1" pos="2 3.95 1" material="m"/>
    <geom name="desk1" type="box" size="0.5 0.3 0.37" pos="1.2 2.9 0.37" euler="0 0 25"
          material="m"/>
    <geom name="cabinet1" type="box" size="0.25 0.25 0.5" pos="3.0 1.0 0.5" euler="0 0 -40"
          material="m"/>
    <geom name="shelf1" type="box" size="0.5 0.15 0.9" pos="3.0 3.2 0.9" euler="0 0 90"
          material="m"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def scene():
    return scene_from_xml(BOXES, "boxes")


def ray_box(origin, dirs, g: Geom):
    """Analytic distance along unit rays to an oriented box (slab method), inf on a miss."""
    rot, c, h = np.array(g.rot), np.array(g.pos), np.array(g.size)
    o = (origin - c) @ rot
    d = dirs @ rot
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-h - o) / d
        t2 = (h - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmax >= np.maximum(tmin, 0)) & (tmin > 0)
    return np.where(hit, tmin, np.inf)


def test_rendered_depth_matches_analytic_ray_box_distances(scene, fresh_seed):
    r = Renderer(scene, 64, 48)
    render = jax.jit(r.render)
    rng = np.random.default_rng(fresh_seed)
    errs = []
    while len(errs) < 4:
        x, y = rng.uniform(0.6, 3.4, 2)
        cam_point = np.array([[x, y, 0.72]])
        if min(signed_distance(g, cam_point)[0] for g in scene.obstacles) < 0.1:
            continue  # the camera must stand in free space
        yaw, pan, tilt = rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1), rng.uniform(-0.4, 0.3)
        fr = render(x, y, yaw, pan, tilt)
        cam = np.asarray(fr.cam_pos, np.float64)
        axes = np.asarray(fr.cam_axes, np.float64)
        rays = pixel_rays(64, 48, np.asarray(fr.intrinsics)).reshape(-1, 3) @ axes
        unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        t = np.min([ray_box(cam, unit, g) for g in scene.obstacles], axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_floor = np.where(unit[:, 2] < 0, -cam[2] / unit[:, 2], np.inf)
        t = np.minimum(t, t_floor)
        zdepth = (t * (unit @ axes[2])).reshape(48, 64)
        got = np.asarray(fr.depth, np.float64)
        hit = np.isfinite(zdepth)
        assert np.array_equal(hit, np.isfinite(got))
        errs.append(np.abs(got[hit] - zdepth[hit]).max())
    assert max(errs) < 1e-4, errs


def test_camera_pose_from_mjx_kinematics_matches_the_sensor_model_and_the_renderer(
    scene, fresh_seed
):
    kin = RobotKinematics(scene.xml)
    pose = jax.jit(kin.camera_pose)
    rendered = jax.jit(Renderer(scene, 32, 24).camera_pose)
    rng = np.random.default_rng(fresh_seed)
    for _ in range(10):
        x, y = rng.uniform(0.5, 3.5, 2)
        yaw, pan, tilt = (
            rng.uniform(-math.pi, math.pi),
            rng.uniform(-2.7, 2.7),
            rng.uniform(-0.4, 0.6),
        )
        pos, axes = pose(x, y, yaw, pan, tilt)
        np.testing.assert_allclose(np.asarray(pos), [x, y, 0.72], atol=1e-5)
        np.testing.assert_allclose(
            np.asarray(axes), np.asarray(geometry.camera_axes(yaw, pan, tilt)), atol=1e-5
        )
        r_pos, r_axes = rendered(x, y, yaw, pan, tilt)
        np.testing.assert_allclose(np.asarray(r_pos), np.asarray(pos), atol=1e-5)
        np.testing.assert_allclose(np.asarray(r_axes), np.asarray(axes), atol=1e-5)


def test_frames_batch_and_exclude_the_robot(scene):
    r = Renderer(scene, 32, 24)
    poses = jnp.array(
        [[2.0, 2.0, 0.0, 0.0, -0.6], [1.0, 1.5, 1.0, 0.3, 0.0], [2.5, 2.5, 3.0, -0.5, 0.2]]
    )
    frames = jax.jit(jax.vmap(lambda p: r.render(*p)))(poses)
    assert frames.rgb.shape == (3, 24, 32, 3) and frames.depth.shape == (3, 24, 32)
    rgb = np.asarray(frames.rgb)
    assert rgb.min() >= 0 and rgb.max() <= 1 and rgb.std() > 0.02
    # looking down at 34 degrees from 0.72 m, the nearest pixels see the floor, not the chassis
    assert np.nanmin(np.asarray(frames.depth[0])) > 0.5


def test_render_command_writes_colour_and_depth(tmp_path):
    out = tmp_path / "f.png"
    assert (
        main(
            [
                "render",
                "--scene",
                "office1",
                "--pose",
                "2.0",
                "1.7",
                "180",
                "--size",
                "80",
                "60",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    col = cv2.imread(str(out))
    dep = cv2.imread(str(tmp_path / "f_depth.png"))
    assert col.shape == (60, 80, 3) and dep.shape == (60, 80, 3) and col.std() > 5
