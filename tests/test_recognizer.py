"""The pixel recognizer: NCC against OpenCV, the template bank, detection rates on rendered frames,
false alarms in the offices, and the calibration fit."""

import math

import chex
import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxsearch import calibration as cal
from jaxsearch import calibration_hall as cal_hall
from jaxsearch import geometry, reference
from jaxsearch.config import ConfigError, Params, StaticConfig, view_angles
from jaxsearch.ncc import cell_edges
from jaxsearch.recognizer import (
    CODE,
    Recognizer,
    RecognizerConfig,
    Template,
    face_code,
    gray,
    ncc_map,
    template_bank,
)
from jaxsearch.render import Renderer
from jaxsearch.scene_world import voxelize
from jaxsearch.scenes import load, scene_from_xml


# each template size compiles anew (40 free sizes in 8..40 took 46 s on the 2-core VM), so the
# sizes come from a fixed set (smallest, odd, largest) and the images vary
@given(
    seed=st.integers(0, 2**31 - 1),
    w=st.sampled_from([8, 13, 40]),
    h=st.sampled_from([8, 21, 40]),
    smooth=st.booleans(),
)
def test_ncc_map_equals_exact_ncc_and_opencv_tm_ccoeff_normed(seed, w, h, smooth):
    rng = np.random.default_rng(seed)
    image = rng.random((48, 64)).astype(np.float32)
    if smooth:  # low-contrast, correlated images stress the float32 sums
        image = cv2.GaussianBlur(image, (0, 0), 3.0) * 0.2 + 0.5
    t = Template(w, h, cell_edges(w), cell_edges(h))
    ours = np.asarray(ncc_map(jnp.asarray(image), t))
    # exact float64 oracle: every window, brute force
    windows = np.lib.stride_tricks.sliding_window_view(image.astype(np.float64), (h, w))
    tz = t.image().astype(np.float64) - t.image().mean()
    wz = windows - windows.mean(axis=(-2, -1), keepdims=True)
    exact = (wz * tz).sum((-2, -1)) / np.sqrt((wz**2).sum((-2, -1)) * (tz**2).sum())
    assert ours.shape == exact.shape
    np.testing.assert_allclose(ours, exact, atol=2e-3)
    if not smooth:  # OpenCV zeroes windows whose float32 sums it cannot trust; ours are exact
        ref = cv2.matchTemplate(image, t.image(), cv2.TM_CCOEFF_NORMED)
        np.testing.assert_allclose(ours, ref, atol=2e-3)


def test_face_code_is_the_code_and_templates_paint_it():
    u = (np.arange(4) - 1.5) / 2  # cell centres, left to right
    v = (1.5 - np.arange(4)) / 2  # top to bottom
    grid = np.asarray(face_code(jnp.asarray(u)[None, :], jnp.asarray(v)[:, None]))
    np.testing.assert_array_equal(grid, np.asarray(CODE))
    t = Template(8, 12, cell_edges(8), cell_edges(12))
    np.testing.assert_array_equal(t.image()[::3, ::2], np.asarray(CODE))


def test_bank_covers_the_range_and_bad_settings_name_the_field():
    intr = np.array([123.2, 123.2, 80, 60])
    bank = template_bank(RecognizerConfig(), intr[0], 160, 120)
    heights = sorted({t.height for t in bank})
    assert heights[0] <= 0.55 * intr[0] * 0.3 / 2.85 + 1  # target at d_max, looked down on
    assert heights[-1] >= int(min(120, 1.3 * 123.2 * 0.3 / 0.35))  # target at d_min
    for field, value in [("threshold", 1.5), ("scale_step", 3.0), ("min_width_ratio", 0.0)]:
        with pytest.raises(ConfigError, match=f"RecognizerConfig.{field}"):
            RecognizerConfig(**{field: value})
    with pytest.raises(ConfigError, match="d_min_m"):
        RecognizerConfig(d_min_m=3.0, d_max_m=2.0)
    with pytest.raises(ConfigError, match="min_size_px"):
        template_bank(RecognizerConfig(d_max_m=20.0), intr[0], 160, 120)
    rec = Recognizer(RecognizerConfig(), intr, 160, 120)
    with pytest.raises(ConfigError, match="built for rgb"):
        rec(jnp.zeros((60, 80, 3)), jnp.zeros((60, 80)))


@pytest.fixture(scope="module")
def hall():
    renderer = Renderer(scene_from_xml(cal.HALL_MJCF, "hall"))
    return renderer, Recognizer(RecognizerConfig(), renderer.intrinsics, 160, 120)


def _rates(conditions):
    rows = cal.measure(conditions, chunk=64)
    return rows["detected"].astype(bool), rows


def binomial_floor(n: int, p: float, alpha: float) -> int:
    """The smallest count c with P(X < c) <= alpha for X ~ Binomial(n, p): a sample of n
    from a rate of at least p holds c successes or more but for a chance of alpha."""
    below = 0.0
    for c in range(n + 1):
        term = math.comb(n, c) * p**c * (1 - p) ** (n - c)
        if below + term > alpha:
            return c
        below += term
    return n


def test_detection_rate_in_range_and_facing_is_at_least_90_percent(fresh_seed):
    """In range and facing, the recognizer detects at least 90 % of the time: 128 fresh
    conditions hold at least the count a rate of 0.9 gives but for a chance of 1e-4 (101).  A
    fixed 90 % of the sample, the test before, fails for a rate of exactly 0.9 half the time
    (seed 255302804: 115 of 128)."""
    seed = fresh_seed  # fresh conditions each run
    cond = cal.sample_conditions(
        seed, 128, distance_range_m=(0.55, 2.95), max_facing_rad=math.radians(45)
    )
    det, rows = _rates(cond)
    assert det.sum() >= binomial_floor(len(det), 0.9, 1e-4), (seed, det.mean())
    # where it fires, its distance estimate is the target's (face depth + half an edge)
    err = np.abs(rows["estimated_distance_m"][det] - rows["distance_m"][det])
    assert np.median(err) < 0.1, (seed, np.median(err))


def test_about_zero_beyond_45_degrees_of_facing_or_beyond_range(fresh_seed):
    seed = fresh_seed
    turned = cal.sample_conditions(
        seed,
        64,
        distance_range_m=(0.6, 2.9),
        min_facing_rad=math.radians(55),
        max_facing_rad=math.radians(90),
    )
    far = cal.sample_conditions(seed + 1, 64, distance_range_m=(3.15, 4.5))
    assert _rates(turned)[0].mean() <= 0.05, seed
    assert _rates(far)[0].mean() <= 0.03, seed


def test_no_false_alarms_in_an_office_without_target():
    config = StaticConfig()
    scene = load("office1")
    world = voxelize(scene, config)
    renderer = Renderer(scene)
    rec = Recognizer(RecognizerConfig(), renderer.intrinsics, 160, 120)
    angles = np.asarray(view_angles(config, Params()))
    pos = np.asarray(world.positions)
    pi, vi = np.meshgrid(np.arange(len(pos)), np.arange(len(angles)), indexing="ij")
    pi, vi = pi.ravel()[::2], vi.ravel()[::2]
    park = jnp.asarray([0.0, 0.0, -100.0])

    def score(x, y, pan, tilt):
        f = renderer.render(x, y, 0.0, pan, tilt, park, 0.0)
        return rec(f.rgb, f.depth)

    out = jax.jit(jax.vmap(score))(
        *(jnp.asarray(a) for a in (pos[pi, 0], pos[pi, 1], angles[vi, 0], angles[vi, 1]))
    )
    assert not np.any(out.detected), np.max(out.score)


def test_recognizer_jit_vmap_per_frame_and_compile_once(hall):
    renderer, rec = hall
    rand = cal.sample_conditions(5, 3, distance_range_m=(0.8, 2.5))
    head_on = cal.sample_conditions(6, 1, distance_range_m=(1.0, 2.0), max_facing_rad=0.05)
    cat = lambda name: jnp.concatenate(  # noqa: E731
        [jnp.asarray(getattr(rand, name)), jnp.asarray(getattr(head_on, name))]
    )
    frames = jax.jit(jax.vmap(lambda *a: renderer.render(*a)))(
        cat("x"), cat("y"), cat("yaw"), jnp.zeros(4), cat("tilt"), cat("target_pos"),
        cat("target_yaw"),
    )  # fmt: skip
    counted = chex.assert_max_traces(rec.__call__, n=1)
    run = jax.jit(jax.vmap(counted))
    batched = run(frames.rgb, frames.depth)
    # each frame's verdict is its own: a permuted batch gives the permuted verdicts (no retrace)
    perm = np.array([2, 0, 3, 1])
    permuted = run(frames.rgb[perm], frames.depth[perm])
    np.testing.assert_array_equal(np.asarray(permuted.detected), np.asarray(batched.detected)[perm])
    np.testing.assert_allclose(
        np.asarray(permuted.score), np.asarray(batched.score)[perm], atol=1e-6
    )
    assert np.all(np.isfinite(np.asarray(batched.score)))
    # an upside-down code is not the target: its rows come out negated, and the best a window
    # can do is to cover half of the code (about 1 / sqrt 2)
    flipped = run(
        frames.rgb.at[0].set(frames.rgb[3, ::-1]), frames.depth.at[0].set(frames.depth[3, ::-1])
    )
    assert bool(batched.detected[3]) and float(batched.score[3]) > 0.8
    assert float(flipped.score[0]) < 0.8 < float(flipped.score[3])
    assert gray(frames.rgb).shape == (4, 120, 160)


def test_recognizer_matches_the_numpy_reference_on_rendered_frames(hall, fresh_seed):
    renderer, rec = hall
    seed = fresh_seed
    cond = cal.sample_conditions(seed, 10, distance_range_m=(0.4, 3.4), max_facing_rad=1.2)
    frames = jax.jit(jax.vmap(lambda *a: renderer.render(*a)))(
        *(jnp.asarray(getattr(cond, f)) for f in ("x", "y", "yaw")),
        jnp.zeros(10), jnp.asarray(cond.tilt), jnp.asarray(cond.target_pos),
        jnp.asarray(cond.target_yaw),
    )  # fmt: skip
    ours = jax.jit(jax.vmap(rec.__call__))(frames.rgb, frames.depth)
    thr = rec.config.threshold
    for i in range(10):
        want = reference.recognize(
            np.asarray(gray(frames.rgb[i])), np.asarray(frames.depth[i]), rec.bank,
            rec.config, float(rec.intrinsics[0]), rec._ray_norm.astype(np.float64),
        )  # fmt: skip
        score = float(ours.score[i])
        assert abs(score - want[0]) <= 2e-3, (seed, i, score, want)
        if abs(want[0] - thr) > 2e-3:
            assert bool(ours.detected[i]) == (want[0] >= thr), (seed, i)
        if want[0] > 0.5:  # a real match: the same place (neighbouring windows may tie)
            assert abs(int(ours.row[i]) - want[1]) <= 2 and abs(int(ours.col[i]) - want[2]) <= 2


def test_fit_recovers_a_known_profile_from_bernoulli_draws(fresh_seed):
    """b_max within 0.06: over 30 seeds at 6000 draws its error had sd 0.028 (a 3% chance of
    failing the bound); at 24000 draws it had sd 0.017 over 12 seeds (the bound 3.5 sd)."""
    rng = np.random.default_rng(fresh_seed)
    n = 24000
    truth = {
        "b_max": 0.85,
        "d_plateau_m": 1.2,
        "sigma_d_m": 0.8,
        "alpha_plateau_rad": 0.15,
        "sigma_alpha_rad": 0.25,
        "facing_limit_rad": math.radians(40),
    }
    rows = {
        "distance_m": rng.uniform(0.3, 4.0, n),
        "off_axis_rad": rng.uniform(0, 0.6, n),
        "facing_rad": rng.uniform(-1.6, 1.6, n),
    }
    p = np.asarray(cal.detection_model(truth, cal.model_columns(rows), 0.5, 3.0))
    rows["detected"] = rng.random(n) < p
    fit = cal.fit_profile(rows, 0.5, 3.0, steps=2500)
    assert abs(fit["b_max"] - truth["b_max"]) < 0.06
    assert abs(fit["facing_limit_rad"] - truth["facing_limit_rad"]) < math.radians(3)
    # the fitted curve, not each parameter (plateau and width trade off), matches the truth's
    grid = {k: jnp.asarray(v) for k, v in zip(
        ("distance_m", "off_axis_rad", "facing_rad"),
        np.meshgrid(np.linspace(0.5, 3, 11), np.linspace(0, 0.6, 7), [0.0]), strict=True,
    )}  # fmt: skip
    fitted = cal.detection_model(fit, grid, 0.5, 3.0)
    true = cal.detection_model(truth, grid, 0.5, 3.0)
    assert float(jnp.max(jnp.abs(fitted - true))) < 0.1
    assert fit["nll"] < fit["nll_start"]


def test_shipped_profile_is_the_rendered_default():
    record = cal.load_profile()
    assert record["summary"]["in_range_and_facing_45"]["rate"] >= 0.9
    assert record["summary"]["facing_beyond_55"]["rate"] <= 0.02
    assert record["recognizer"]["threshold"] == RecognizerConfig().threshold
    params = cal.rendered_params()
    assert params.model.b_max == pytest.approx(record["fit"]["b_max"])
    assert params.facing_limit_rad == pytest.approx(record["fit"]["facing_limit_rad"])
    assert params.model.d_max_m == RecognizerConfig().d_max_m
    for k in cal.PROFILE_TERMS:  # every term beyond distance and off-axis angle is fitted
        assert getattr(params.model, k) == pytest.approx(record["fit"][k])
    assert params.model.edge_plateau_m > 0 and params.model.elevation_plateau_rad < 1.0
    assert params.model.near_plateau_m > 0.5 and params.model.hidden_rate > 0.5


def test_the_shipped_b_predicts_the_recognizer_at_the_frame_edge_and_off_axis():
    """The calibration report's observed against predicted rates (issue 24, item 4): within
    0.08 in every edge-clearance and off-axis bin of >= 100 frames (the gaps measured: at most
    0.07 and 0.03).  The near range (0.5-0.75 m: 0.56 observed, 0.70 predicted) and looking
    down steeply are known misfits (docs/rendered.md)."""
    summary = cal.load_profile()["summary"]
    for key in ("by_edge_m", "by_off_axis_rad"):
        bins = [b for b in summary[key] if b["n"] >= 100]
        assert len(bins) >= 5, key
        for b in bins:
            assert abs(b["rate"] - b["predicted"]) <= 0.08, (key, b)


def test_sampled_edge_clearance_is_the_geometry_of_the_frame(fresh_seed):
    cond = cal.sample_conditions(fresh_seed, 200, edge_share=0.5)
    fov_h, fov_v = math.radians(66.0), math.radians(50.0)
    cam = np.stack([cond.x, cond.y, np.full_like(cond.x, 0.72)], axis=-1)
    axes = geometry.camera_axes(jnp.asarray(cond.yaw), 0.0, jnp.asarray(cond.tilt))
    coords = jnp.einsum("nij,nj->ni", axes, jnp.asarray(cond.target_pos - cam))
    want = np.asarray(geometry.edge_clearance(coords, fov_h, fov_v))
    np.testing.assert_allclose(cond.edge_m, want, atol=1e-4)
    assert (cond.edge_m >= -1e-5).all()  # every centre inside the frame
    half = cal.TARGET_EDGE_M / 2
    assert (cond.edge_m < half).mean() > 0.1  # and some cubes cut off by its edge


def _in_range_conditions(rng, n: int, max_facing_rad: float) -> dict[str, np.ndarray]:
    """Uniform synthetic conditions inside the range, for the fit-recovery tests."""
    return {
        "distance_m": rng.uniform(0.5, 3.0, n),
        "off_axis_rad": rng.uniform(0, 0.5, n),
        "facing_rad": rng.uniform(-max_facing_rad, max_facing_rad, n),
        "edge_m": rng.uniform(0.0, 0.8, n),
        "elevation_rad": rng.uniform(-0.8, 0.8, n),
    }


def test_fit_recovers_the_edge_and_elevation_terms(fresh_seed):
    """From Bernoulli draws of a known model with edge and elevation terms, the fitted curve
    over edge clearance and elevation is the truth's within 0.1."""
    rng = np.random.default_rng(fresh_seed)
    n = 24000
    truth = {
        "b_max": 0.9, "d_plateau_m": 2.0, "sigma_d_m": 1.0, "alpha_plateau_rad": 0.3,
        "sigma_alpha_rad": 0.3, "facing_limit_rad": math.radians(45), "edge_plateau_m": 0.18,
        "sigma_edge_m": 0.07, "elevation_plateau_rad": 0.3, "sigma_elevation_rad": 0.3,
    }  # fmt: skip
    rows = _in_range_conditions(rng, n, max_facing_rad=0.6)
    p = np.asarray(cal.detection_model(truth, cal.model_columns(rows), 0.5, 3.0))
    rows["detected"] = rng.random(n) < p
    fit = cal.fit_profile(rows, 0.5, 3.0, steps=2500)
    e, v = (jnp.asarray(x) for x in np.meshgrid(np.linspace(0, 0.8, 9), np.linspace(-0.8, 0.8, 9)))
    one = jnp.ones_like(e)
    grid = {"distance_m": one * 1.5, "off_axis_rad": one * 0.1, "facing_rad": one * 0.0,
            "edge_m": e, "elevation_rad": v}  # fmt: skip
    fitted = cal.detection_model(fit, grid, 0.5, 3.0)
    true = cal.detection_model(truth, grid, 0.5, 3.0)
    assert float(jnp.max(jnp.abs(fitted - true))) < 0.1, fit


def test_an_occluder_hides_the_cube_by_its_visible_fraction(fresh_seed):
    """The hall's occluder panel: parked, the cube is whole and found as before; standing across
    the line of sight at mid-way, it hides the cube (visible fraction 0, centre unseen, no
    detection); shifted sideways so that its edge is on the line of sight, it hides part of it.
    Sampled occlusions span the visible fractions from 0 to 1."""
    cond = cal.sample_conditions(fresh_seed, 3, distance_range_m=(1.2, 2.5), max_facing_rad=0.3)
    cam = np.stack([cond.x, cond.y], axis=1)
    u = cond.target_pos[:, :2] - cam
    horiz = np.linalg.norm(u, axis=1, keepdims=True)
    u = u / horiz
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    yaw = np.arctan2(normal[:, 1], normal[:, 0]).astype(np.float32)
    z = np.full((3, 1), cal.OCCLUDER_HALF_M[2])

    def at(side_m):
        xy = cam + u * horiz / 2 + normal * side_m
        return cal.Occluders(np.concatenate([xy, z], axis=1).astype(np.float32), yaw)

    parked = cal.measure(cond)
    assert (parked["visible_fraction"] == 1).all() and parked["centre_seen"].all()
    assert (parked["probe_fraction"] == 1).all() and parked["centre_clear"].all()
    hidden = cal.measure(cond, occluders=at(0.0))
    assert (hidden["visible_fraction"] == 0).all() and not hidden["centre_seen"].any()
    assert (hidden["probe_fraction"] == 0).all() and not hidden["centre_clear"].any()
    assert not hidden["detected"].any()
    half = cal.measure(cond, occluders=at(cal.OCCLUDER_HALF_M[0]))  # its edge on the centre
    assert ((half["visible_fraction"] > 0.25) & (half["visible_fraction"] < 0.75)).all()
    assert ((half["probe_fraction"] > 0) & (half["probe_fraction"] < 1)).all()
    away = cal.measure(cond, occluders=at(3.0))  # beside the line of sight: nothing hidden
    assert (away["visible_fraction"] == 1).all() and (away["probe_fraction"] == 1).all()
    np.testing.assert_array_equal(away["detected"], parked["detected"])
    sampled, occ = cal.sample_occlusions(fresh_seed, 48)
    vf = cal.measure(sampled, occluders=occ)["visible_fraction"]
    assert (vf == 0).any() and ((vf > 0.05) & (vf < 0.95)).sum() >= 10 and (vf == 1).any()
    with pytest.raises(ValueError, match="occluders"):
        cal.measure(cond, occluders=cal.Occluders(occ.pos[:2], occ.yaw[:2]))
    renderer = Renderer(scene_from_xml(cal.HALL_MJCF, "calibration_hall"))
    for name in ("floor", "nosuch"):  # a plane, and no geom: not a box a frame may move
        with pytest.raises(ValueError, match=name):
            renderer.box_geom(name)


def test_segments_miss_box_hand_cases():
    """A unit box at the origin turned 45 degrees: a segment through it is blocked, one that
    stops short, passes beside it (where the unturned box would block) or above it is not; and
    random segments agree with a dense sampling of each."""
    half = jnp.asarray([0.5, 0.5, 0.5])
    cases = [
        ((-3.0, 0.0, 0.0), (3.0, 0.0, 0.0), False),  # straight through
        ((-3.0, 0.0, 0.0), (-1.0, 0.0, 0.0), True),  # stops before its corner (x = -0.707)
        ((-3.0, 3.9, 0.0), (3.9, -3.0, 0.0), True),  # x + y = 0.9: beside it, through (0.45,
        # 0.45), which the unturned box holds
        ((-3.0, 0.0, 0.6), (3.0, 0.0, 0.6), True),  # above it
        ((-3.0, 0.0, 0.49), (3.0, 0.0, 0.49), False),  # just under its top face
    ]
    for a, b, want in cases:
        got = cal_hall.segments_miss_box(
            jnp.asarray(a), jnp.asarray([b]), jnp.zeros(3), half, math.pi / 4
        )
        assert bool(got[0]) == want, (a, b)
    rng = np.random.default_rng(7)  # against a dense sampling of each segment
    p0 = jnp.asarray(rng.uniform(-2, 2, 3))
    p1 = jnp.asarray(rng.uniform(-2, 2, (400, 3)))
    yaw = 0.3
    got = np.asarray(cal_hall.segments_miss_box(p0, p1, jnp.zeros(3), half, yaw))
    t = np.linspace(0, 1, 4001)[None, :, None]
    pts = np.asarray(p0) + t * (np.asarray(p1)[:, None, :] - np.asarray(p0))
    c, s_ = math.cos(yaw), math.sin(yaw)
    local = pts @ np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    inside = (np.abs(local) <= 0.5).all(-1).any(-1)
    assert np.mean(got == ~inside) > 0.99


def test_fit_recovers_the_near_range_and_hidden_terms(fresh_seed):
    """From Bernoulli draws of a known model with a near-range falloff, a steeper fall looking
    down and a hidden term, the fit's likelihood is at least the truth's (the optimizer reached
    the maximum), and its curves over distance (at the centres of six bins: at the ends of the
    data a Gaussian tail fitted to 0.5 m of it can miss by 0.12, seed 1070522930), elevation and
    the probes seen are the truth's within 0.1."""
    rng = np.random.default_rng(fresh_seed)
    n = 30000
    truth = {
        "b_max": 0.95, "d_plateau_m": 2.5, "sigma_d_m": 1.0, "alpha_plateau_rad": 0.3,
        "sigma_alpha_rad": 0.3, "facing_limit_rad": math.radians(45), "facing_width_rad": 0.08,
        "near_plateau_m": 1.0, "sigma_near_m": 0.25, "edge_plateau_m": 0.1, "sigma_edge_m": 0.05,
        "elevation_plateau_rad": 0.2, "sigma_elevation_rad": 0.3, "elevation_down_scale": 1.8,
        "hidden_rate": 1.2,
    }  # fmt: skip
    rows = {
        **_in_range_conditions(rng, n, max_facing_rad=1.2),
        "probe_fraction": np.where(rng.random(n) < 0.5, 1.0, rng.integers(0, 9, n) / 8),
        "centre_clear": rng.random(n) < 0.9,
    }
    p = np.clip(np.asarray(cal.detection_model(truth, cal.model_columns(rows), 0.5, 3.0)), 1e-6,
                1 - 1e-6)  # fmt: skip
    rows["detected"] = rng.random(n) < p
    fit = cal.fit_profile(rows, 0.5, 3.0, steps=3000)
    y = rows["detected"]
    assert fit["nll"] <= -np.mean(y * np.log(p) + (1 - y) * np.log1p(-p)) + 1e-4, fit
    centres = 0.5 + (np.arange(6) + 0.5) * 2.5 / 6
    d, el, pf = (jnp.asarray(x) for x in np.meshgrid(
        centres, np.linspace(-0.8, 0.8, 9), np.arange(9) / 8))  # fmt: skip
    one = jnp.ones_like(d)
    grid = {"distance_m": d, "off_axis_rad": one * 0.1, "facing_rad": one * 0.0,
            "edge_m": one * 0.5, "elevation_rad": el, "probe_fraction": pf}  # fmt: skip
    fitted = cal.detection_model(fit, grid, 0.5, 3.0)
    true = cal.detection_model(truth, grid, 0.5, 3.0)
    assert float(jnp.max(jnp.abs(fitted - true))) < 0.1, fit
    turned = {**{k: v[:1, :1, :1] for k, v in grid.items()}, "facing_rad": jnp.asarray(0.75)}
    gap = cal.detection_model(fit, turned, 0.5, 3.0) - cal.detection_model(truth, turned, 0.5, 3.0)
    assert abs(float(gap.ravel()[0])) < 0.1  # the facing width: 43 deg is on the slope


def test_the_occlusion_report_is_the_model_of_the_probes_and_zero_where_the_centre_is_hidden():
    """experiments/calibrate.py's occlusion report, on hand-made rows: per bin of the probes seen
    (rows whose centre is in sight) and per visible-fraction bin, the recognizer's rate and the
    model's mean P: b * exp(-hidden_rate * h) where the centre's line of sight is clear, 0 where
    not; the shipped record holds such a report over all its occluded frames."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "calibrate.py"
    spec = importlib.util.spec_from_file_location("calibrate_script", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    record = cal.load_profile()
    fit, rc = record["fit"], RecognizerConfig()
    n = 4
    rows = {
        "distance_m": np.full(n, 1.5, np.float32),
        "off_axis_rad": np.zeros(n, np.float32),
        "facing_rad": np.zeros(n, np.float32),
        "edge_m": np.ones(n, np.float32),
        "elevation_rad": np.zeros(n, np.float32),
        "visible_fraction": np.array([0.0, 0.6, 0.6, 1.0], np.float32),
        "probe_fraction": np.array([0.0, 0.5, 0.5, 1.0], np.float32),
        "centre_seen": np.array([False, True, False, True]),
        "centre_clear": np.array([False, True, False, True]),
        "detected": np.array([False, True, False, True]),
    }
    b = float(cal.predicted_rates(fit, {k: v[3:] for k, v in rows.items()}, 0.5, 3.0)[0])
    assert 0.5 < b <= 1.0
    half = b * math.exp(-fit["hidden_rate"] * 0.5)
    report = script.occlusion_report(rows, fit, rc)
    by = {r["lo"]: r for r in report["by_visible_fraction"]}
    assert by[0.0]["n"] == 1 and by[0.0]["rate"] == 0 and by[0.0]["predicted"] == 0
    assert by[0.5]["n"] == 2 and by[0.5]["rate"] == 0.5
    assert by[0.5]["predicted"] == pytest.approx(half / 2, rel=1e-5)
    assert by[0.999]["n"] == 1 and by[0.999]["predicted"] == pytest.approx(b, rel=1e-5)
    probes = {round(r["lo"] * 8 + 0.5): r for r in report["by_probe_fraction"]}
    assert probes[0]["n"] == 0  # its centre is hidden: not in this report
    assert probes[4]["n"] == 1 and probes[4]["predicted"] == pytest.approx(half, rel=1e-5)
    assert probes[8]["n"] == 1 and probes[8]["rate"] == 1
    shipped = record["occlusion"]
    assert sum(r["n"] for r in shipped["by_visible_fraction"]) == record["occluded_samples"]
    hidden = shipped["by_visible_fraction"][0]
    assert hidden["rate"] == 0 and hidden["predicted"] == 0  # wholly hidden: never found


def _variants_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "calibration_variants.py"
    spec = importlib.util.spec_from_file_location("calibration_variants", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_calibration_variants_neutralize_the_shipped_terms_and_recover_a_signed_limit(
    fresh_seed, tmp_path
):
    """experiments/calibration_variants.py: with the variant's own values set to the shipped
    shape (equal facing limits; a near gate of width -> 0), each variant is the shipped model
    on random conditions; fitted to Bernoulli draws of a model whose facing limit is 40 deg on
    one side and 50 on the other, ``signed_facing`` recovers both within 2 deg; its command
    writes every variant's report."""
    script = _variants_script()
    rng = np.random.default_rng(fresh_seed)
    n = 20000
    rows = {
        **_in_range_conditions(rng, n, max_facing_rad=1.2),
        "probe_fraction": np.ones(n),
        "centre_clear": np.ones(n, bool),
    }
    fit = {k: v for k, v in cal.load_profile()["fit"].items() if k not in ("nll", "nll_start")}
    cols = cal.model_columns(rows)
    shipped = np.asarray(cal.detection_model(fit, cols, 0.5, 3.0))
    same = {**fit, "facing_limit_neg_rad": fit["facing_limit_rad"], "gate_width_m": 1e-9}
    for variant in [("signed_facing",), ("soft_gate",)]:
        got = np.asarray(script.variant_model(same, cols, variant, 0.5, 3.0))
        np.testing.assert_allclose(got, shipped, atol=1e-5)
    truth = {**same, "facing_limit_rad": math.radians(50), "facing_limit_neg_rad": math.radians(40)}
    p = np.asarray(script.variant_model(truth, cols, ("signed_facing",), 0.5, 3.0))
    rows["detected"] = rng.random(n) < p
    values, _ = script.fit_variant(rows, fit, ("signed_facing",), 0.5, 3.0, steps=1500)
    assert abs(math.degrees(values["facing_limit_rad"]) - 50) < 2, values
    assert abs(math.degrees(values["facing_limit_neg_rad"]) - 40) < 2, values
    from jaxsearch.results import write_parquet

    write_parquet({k: np.asarray(v) for k, v in rows.items()}, tmp_path / "rows.parquet")
    out = tmp_path / "v.json"
    assert script.main(["--rows", str(tmp_path / "rows.parquet"), "--steps", "20",
                        "--json", str(out)]) == 0  # fmt: skip
    import json

    record = json.loads(out.read_text())
    assert len(record["variants"]) == 5 and record["frames"] == n
    for v in record["variants"].values():
        assert v["bins"] and {"observed", "predicted", "z"} <= set(v["bins"][0])
