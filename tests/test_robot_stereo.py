"""Stereo depth of the real-robot adapter on the Middlebury pair that scikit-image ships."""

from __future__ import annotations

import json

import cv2
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import belief
from jaxsearch.attention import Attention
from jaxsearch.attention.projection import voxel_saliency
from jaxsearch.config import AttentionParams, StaticConfig
from jaxsearch.frame import Frame, frame_points
from jaxsearch.robot import (
    CalibrationError,
    StereoCalibration,
    StereoRectifier,
    depth_from_disparity,
    disparity,
    disparity_errors,
    middlebury_motorcycle,
)
from jaxsearch.target import TARGET_EDGE_M
from jaxsearch.world import build_world_from_grid


@pytest.fixture(scope="module")
def motorcycle():
    return middlebury_motorcycle()


def test_disparity_against_middlebury_ground_truth(motorcycle):
    left, right, truth, _ = motorcycle
    disp = disparity(left, right, max_disparity=64)
    assert disp.dtype == np.float32 and disp.shape == truth.shape
    err = disparity_errors(disp, truth)
    assert err["coverage"] > 0.8
    assert err["bad2"] < 0.08 and err["bad1"] < 0.1
    assert err["median_px"] < 0.3
    assert np.all(np.isnan(disp[:, :60]) | (disp[:, :60] >= 0))  # no negative disparities


def test_depth_from_disparity_hand_values():
    d = np.array([[10.0, np.nan, -31.0, 0.0]], np.float32)
    z = depth_from_disparity(d, focal_px=1000.0, baseline_m=0.2, doffs_px=30.0)
    assert z[0, 0] == pytest.approx(1000.0 * 0.2 / 40.0)
    assert np.isnan(z[0, 1]) and np.isnan(z[0, 2])
    assert z[0, 3] == pytest.approx(200.0 / 30.0)
    with pytest.raises(ValueError, match="baseline_m"):
        depth_from_disparity(d, 1000.0, 0.0)


def test_disparity_bad_input(motorcycle):
    left, right, _, _ = motorcycle
    with pytest.raises(ValueError, match="sizes differ"):
        disparity(left, right[:, :-1])
    with pytest.raises(ValueError, match="max_disparity"):
        disparity(left, right, max_disparity=0)
    with pytest.raises(ValueError, match="left_rgb"):
        disparity(left[..., 0].astype(np.float32), right)


def test_rectification_recovers_a_rectified_pair(motorcycle, tmp_path):
    """Warp the rectified Middlebury pair by a known rotation of the right camera; the calibration
    written as JSON and as OpenCV YAML rectifies it back to a pair SGBM matches as well."""
    left, right, truth, calib = motorcycle
    h, w = left.shape[:2]
    k = calib.k_left
    k_r = calib.k_right
    angle = np.deg2rad(1.5)
    rot = cv2.Rodrigues(np.array([0.0, angle, 0.3 * angle]))[0]
    # a camera rotated by rot sees the right image through the homography K R K^-1
    warped = cv2.warpPerspective(right, k_r @ rot @ np.linalg.inv(k_r), (w, h))
    raw = {
        "image_size": [w, h],
        "k_left": k.tolist(),
        "k_right": k_r.tolist(),
        "rotation": rot.tolist(),
        "translation": [-calib.baseline_m, 0.0, 0.0],
    }
    (tmp_path / "c.json").write_text(json.dumps(raw))
    fs = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_WRITE)
    for key, value in raw.items():
        fs.write(key, np.asarray(value, np.float64))
    fs.release()
    unrectified = np.isfinite(disparity(left, warped, 96)).mean()
    for name in ("c.json", "c.yaml"):
        rect = StereoRectifier(StereoCalibration.load(tmp_path / name))
        l_rect, r_rect = rect.rectify(left, warped)
        disp = disparity(l_rect, r_rect, 96)
        valid = np.isfinite(disp).mean()
        assert valid > 0.6 and valid > unrectified + 0.15  # rectified rows match again
    with pytest.raises(ValueError, match="calibration is for"):
        rect.rectify(left[:-2], warped[:-2])


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"k_left": [[1, 0], [0, 1]]}, "k_left"),
        ({"image_size": [741]}, "image_size"),
        ({"baseline_m": 0.0}, "baseline"),
        ({"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, "rotation"),
        ({"k_left": [[0, 0, 1], [0, 1, 1], [0, 0, 1]]}, "fx, fy > 0"),
    ],
)
def test_broken_calibration_names_the_field(motorcycle, change, match):
    raw = motorcycle[3].to_dict()
    del raw["translation"]
    raw["baseline_m"] = 0.19
    raw.update(change)
    with pytest.raises(CalibrationError, match=match):
        StereoCalibration.from_dict(raw)


def test_broken_calibration_files(tmp_path):
    with pytest.raises(CalibrationError, match="does not exist"):
        StereoCalibration.load(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        StereoCalibration.load(tmp_path / "bad.json")
    (tmp_path / "bad.yaml").write_text("%YAML:1.0\n: : [\n")
    with pytest.raises(CalibrationError, match="bad.yaml"):
        StereoCalibration.load(tmp_path / "bad.yaml")


def test_middlebury_pair_flows_into_a_belief_grid(motorcycle):
    """Stereo depth -> Frame -> AIM + backprojection -> voxel saliency -> belief update.

    The room is empty (every free voxel up to 2.5 m may hold the target), the camera 1.25 m up
    looking along +y.  The template is a patch of the left image; the voxels raised are exactly
    those the salient pixels' stereo points fall in (a NumPy reference), and the update keeps
    the belief a distribution with p_out."""
    left, right, _, calib = motorcycle
    rect = StereoRectifier(calib)
    rgb, depth = rect.depth(left, right, max_disparity=64)
    axes = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])  # right, up, forward = +y
    cam = np.array([3.0, 0.2, 1.25])
    frame = Frame.from_arrays(rgb, depth, rect.intrinsics, cam, axes)
    config = StaticConfig(voxel_size_m=0.1, support_band_m=2.5, target_height_band_m=(0.05, 2.45))
    occupancy = np.zeros((60, 60, 25), bool)
    world = build_world_from_grid(occupancy, np.zeros(3), 0.1, config, "empty")
    template = left[180:260, 330:430]  # a patch of the motorcycle's body
    attention = Attention(template)
    params = AttentionParams(enabled=True)
    maps = attention.maps(frame.rgb[None], params)
    sal = np.asarray(attention.frame_saliency(frame, world, params, d_max_m=2.0, max_range_m=6.0))
    assert np.all(np.isfinite(sal)) and sal.min() >= 0.0 and sal.max() > 0.1
    # reference: the salient pixels' points, beyond 2 m of the camera, binned by hand
    pts = np.asarray(frame_points(frame)).reshape(-1, 3)
    s = np.asarray(maps.salient[0]).reshape(-1)
    dist = np.linalg.norm(pts - cam, axis=1)
    ok = np.isfinite(dist) & (dist <= 6.0) & (s > 0)
    ijk = np.floor(pts[ok] / 0.1).astype(int)
    inside = np.all((ijk >= 0) & (ijk < occupancy.shape), axis=1)
    flat = np.ravel_multi_index(ijk[inside].T, occupancy.shape)
    adm = np.asarray(world.admissible_index)
    pos = np.searchsorted(adm, flat)
    hit = (pos < adm.size) & (adm[np.minimum(pos, adm.size - 1)] == flat)
    centres = np.asarray(world.admissible_centers)[pos[hit]]
    far = np.linalg.norm(centres - cam, axis=1) > 2.0
    expected = np.zeros(world.num_admissible)
    np.maximum.at(expected, pos[hit][far], s[ok][inside][hit][far])
    # the projection of this salient map is exactly the reference
    projected = np.asarray(voxel_saliency(frame, maps.salient[0], world, 2.0, 6.0))
    np.testing.assert_allclose(projected, expected, rtol=1e-6, atol=1e-7)
    # the pipeline's own call (the surface rule, AttentionConfig's default) recomputes the maps;
    # float32 rounding may differ (1e-5 seen)
    surface = voxel_saliency(frame, maps.salient[0], world, 2.0, 6.0, TARGET_EDGE_M / 2)
    assert np.mean(np.abs(sal - np.asarray(surface)) > 1e-3) < 1e-3
    p0 = jnp.full(world.num_admissible, 0.95 / world.num_admissible, jnp.float32)
    p1, out1 = belief.saliency_update(p0, jnp.float32(0.05), jnp.asarray(sal), 20.0)
    p1 = np.asarray(p1)
    assert np.all(p1 >= 0) and p1.sum() + float(out1) == pytest.approx(1.0, abs=1e-5)
    raised = sal > 0.1
    assert p1[raised].min() > p0[0] and p1[~(sal > 0)].max() < p0[0]
