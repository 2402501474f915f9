import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import geometry, reference, sensor
from jaxsearch.config import DetectionProfile, Params

FOV_H, FOV_V = math.radians(66), math.radians(50)
ZERO1 = jnp.zeros(1)  # rise above the optical centre (m): no elevation
Z4000 = jnp.zeros(4000)


def test_plateau_gaussian_hand_values():
    g = sensor.plateau_gaussian(jnp.array([0.0, 1.5, 3.0, 4.5]), 1.5, 1.5)
    np.testing.assert_allclose(np.asarray(g), [1, 1, math.exp(-0.5), math.exp(-2)], rtol=1e-6)


def test_detection_profile_hand_value():
    prof = DetectionProfile()
    # 2.5 m away, 20 deg off axis (horizontal), in frustum, visible
    d, a = 2.5, math.radians(20)
    pt = jnp.array([[d * math.sin(a), 0.0, d * math.cos(a)]], jnp.float32)
    b = float(sensor.detection_probability(pt, jnp.array([True]), prof, FOV_H, FOV_V, ZERO1)[0])
    want = (
        0.95
        * math.exp(-0.5 * (1.0 / 1.5) ** 2)
        * math.exp(-0.5 * (math.radians(10) / math.radians(25)) ** 2)
    )
    assert math.isclose(b, want, rel_tol=1e-5)
    # out of range / out of frustum / occluded -> 0
    for p, vis in [
        ([0, 0, 3.2], True),
        ([0, 0, 0.4], True),
        ([2.0, 0, 1.0], True),
        ([0, 0, 1.0], False),
    ]:
        assert (
            float(
                sensor.detection_probability(
                    jnp.array([p], jnp.float32), jnp.array([vis]), prof, FOV_H, FOV_V, ZERO1
                )[0]
            )
            == 0.0
        )


def test_edge_and_elevation_terms_hand_values():
    """A point 0.02 m inside the frame's right edge, 0.6 rad below the optical centre: the edge
    term is g(-0.02; -0.08, 0.04), the elevation term g(0.6; 0.3, 0.2)."""
    prof = DetectionProfile(
        d_plateau_m=5.0, alpha_plateau_rad=1.5, edge_plateau_m=0.08, sigma_edge_m=0.04,
        elevation_plateau_rad=0.3, sigma_elevation_rad=0.2,
    )  # fmt: skip
    h = FOV_H / 2
    z = 2.0
    x = (z * math.sin(h) - 0.02) / math.cos(h)  # clearance 0.02 m from the side plane
    pt = jnp.array([[x, 0.0, z]], jnp.float32)
    d = math.hypot(x, z)
    rise = jnp.array([-d * math.sin(0.6)], jnp.float32)
    b = float(sensor.detection_probability(pt, jnp.array([True]), prof, FOV_H, FOV_V, rise)[0])
    want = 0.95 * math.exp(-0.5 * (0.06 / 0.04) ** 2) * math.exp(-0.5 * (0.3 / 0.2) ** 2)
    assert math.isclose(b, want, rel_tol=1e-4)
    clearance = float(geometry.edge_clearance(pt, FOV_H, FOV_V)[0])
    assert math.isclose(clearance, 0.02, abs_tol=1e-5)


def test_near_range_downward_elevation_and_hidden_terms_hand_values():
    """On the optical axis 0.7 m away, looking down 0.2 rad, 3 of 8 probes hidden: the near
    term is g(-0.7; -0.9, 0.1), the elevation term g(2 * 0.2; 0.1, 0.3) (looking down counts
    twice), the hidden term exp(-1.5 * 3/8).  Looking up instead, the elevation term is
    g(0.2; 0.1, 0.3)."""
    prof = DetectionProfile(
        d_plateau_m=5.0, alpha_plateau_rad=1.5, near_plateau_m=0.9, sigma_near_m=0.1,
        elevation_plateau_rad=0.1, sigma_elevation_rad=0.3, elevation_down_scale=2.0,
        hidden_rate=1.5,
    )  # fmt: skip
    pt = jnp.array([[0.0, 0.0, 0.7]], jnp.float32)
    vis = jnp.array([True])
    seen = jnp.array([5 / 8], jnp.float32)
    g = lambda x, x0, s: math.exp(-0.5 * (max(x - x0, 0.0) / s) ** 2)  # noqa: E731
    near, hidden = g(-0.7, -0.9, 0.1), math.exp(-1.5 * 3 / 8)
    for rise, steep in ((-0.7 * math.sin(0.2), 0.4), (0.7 * math.sin(0.2), 0.2)):
        r = jnp.array([rise], jnp.float32)
        b = float(sensor.detection_probability(pt, vis, prof, FOV_H, FOV_V, r, seen)[0])
        assert math.isclose(b, 0.95 * near * g(steep, 0.1, 0.3) * hidden, rel_tol=1e-4)
    whole = float(sensor.detection_probability(pt, vis, prof, FOV_H, FOV_V, ZERO1)[0])
    assert math.isclose(whole, 0.95 * near, rel_tol=1e-4)  # no probes given: wholly seen


def test_the_default_edge_and_elevation_terms_leave_b_unchanged(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    pts = jnp.asarray(rng.uniform(-3.5, 3.5, (4000, 3)), jnp.float32)
    rise = jnp.asarray(rng.uniform(-3, 3, 4000), jnp.float32)
    vis = jnp.ones(4000, bool)
    seen = jnp.asarray(rng.integers(0, 9, 4000) / 8, jnp.float32)
    prof = DetectionProfile()
    flat = DetectionProfile(edge_plateau_m=0.0, elevation_plateau_rad=math.pi / 2)
    a = sensor.detection_probability(pts, vis, prof, FOV_H, FOV_V, rise, seen)
    b = sensor.detection_probability(pts, vis, flat, FOV_H, FOV_V, jnp.zeros(4000))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_detection_matches_reference_on_random_points(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    prof = DetectionProfile(
        b_max=float(rng.uniform(0.5, 1)),
        d_plateau_m=float(rng.uniform(0.5, 2)),
        sigma_d_m=float(rng.uniform(0.3, 2)),
        edge_plateau_m=float(rng.uniform(0.0, 0.3)),
        sigma_edge_m=float(rng.uniform(0.02, 0.2)),
        elevation_plateau_rad=float(rng.uniform(0.1, 1.2)),
        sigma_elevation_rad=float(rng.uniform(0.05, 0.5)),
        near_plateau_m=float(rng.uniform(0.0, 1.5)),
        sigma_near_m=float(rng.uniform(0.05, 0.5)),
        elevation_down_scale=float(rng.uniform(0.5, 3.0)),
        hidden_rate=float(rng.uniform(0.0, 4.0)),
    )
    pts = rng.uniform(-3.5, 3.5, (20000, 3)).astype(np.float32)
    pts[:, 2] = np.abs(pts[:, 2])  # mostly in front of the camera
    rise = rng.uniform(-2.0, 2.0, 20000).astype(np.float32)
    vis = rng.random(20000) < 0.8
    seen = rng.integers(0, 9, 20000) / 8
    got = np.asarray(
        sensor.detection_probability(
            jnp.asarray(pts), jnp.asarray(vis), prof, FOV_H, FOV_V, jnp.asarray(rise),
            jnp.asarray(seen, jnp.float32),
        )
    )  # fmt: skip
    want = reference.detection(pts.astype(np.float64), vis, prof, FOV_H, FOV_V, rise, seen)
    assert np.mean((got > 0) != (want > 0)) < 1e-3
    both = (got > 0) & (want > 0)
    np.testing.assert_allclose(got[both], want[both], rtol=1e-4)
    assert both.sum() > 300


def test_soft_detection_tends_to_hard_away_from_edges(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    prof = DetectionProfile()
    pts = rng.uniform(-3.5, 3.5, (4000, 3)).astype(np.float32)
    coords = jnp.asarray(pts)
    m_h, m_v, d = (np.asarray(x) for x in geometry.frustum_margins(coords, FOV_H, FOV_V))
    margin = np.minimum.reduce([np.abs(m_h), np.abs(m_v), np.abs(d - 0.5), np.abs(d - 3.0)])
    far = margin > 0.05
    hard = np.asarray(
        sensor.detection_probability(coords, jnp.ones(4000, bool), prof, FOV_H, FOV_V, Z4000)
    )
    errs = []
    for s in (10.0, 100.0, 1000.0):
        soft = np.asarray(
            sensor.detection_probability_soft(coords, jnp.ones(4000), prof, FOV_H, FOV_V, s, Z4000)
        )
        errs.append(np.abs(soft - hard)[far].max())
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-6


def test_soft_detection_gradients_reach_view_and_model_parameters():
    prof = DetectionProfile()
    pts = jnp.array([[0.3, 0.1, 2.0], [-0.8, 0.2, 2.5], [1.5, -0.3, 1.0]], jnp.float32)

    def prob(pan, b_max):
        axes = geometry.camera_axes(0.0, pan, 0.0)
        coords = geometry.camera_coordinates(pts, jnp.zeros(3), axes)
        p = DetectionProfile(b_max=b_max)
        return jnp.sum(
            sensor.detection_probability_soft(
                coords, jnp.ones(3), p, FOV_H, FOV_V, 20.0, jnp.zeros(3)
            )
        )

    g_pan, g_b = jax.grad(prob, argnums=(0, 1))(jnp.float32(0.2), jnp.float32(prof.b_max))
    assert np.isfinite(g_pan) and g_pan != 0 and g_b > 0


@pytest.mark.parametrize(
    "yaw_deg, expected",
    [(180, True), (180 + 44, True), (180 - 44, True), (180 + 46, False), (0, False), (90, False)],
)
def test_facing_rule(yaw_deg, expected):
    # camera at the origin, target 2 m along +x: the front must point back along -x
    target = jnp.array([2.0, 0.0, 0.7])
    cam = jnp.array([0.0, 0.0, 0.72])
    got = bool(
        sensor.faces_camera(target, jnp.float32(math.radians(yaw_deg)), cam, math.radians(45))
    )
    assert got == expected


def test_cost_model_hand_values():
    p = Params()
    # pan 35 deg and tilt 20 deg together: the pan axis is slower: 35 * 0.027 s
    t = float(sensor.look_cost(0.0, 0.0, math.radians(35), math.radians(20), p))
    assert math.isclose(t, 35 * 0.027 + 64.0, rel_tol=1e-5)
    t_att = float(sensor.look_cost(0.0, 0.0, 0.0, 0.0, p, attention=True))
    assert math.isclose(t_att, 64.0 + 1.2, rel_tol=1e-6)
    assert math.isclose(float(sensor.travel_time(3.5, p)), 10.0, rel_tol=1e-6)
