"""The camera's view geometry as traced values (``Params.view``): the tilts and the height.

Runs with another geometry take the NumPy reference's decisions; a world refuses a camera
height it was not built for; the relaxed frame and range edges keep the hard forward pass
(straight-through) and give gradients equal to finite differences (soft); the tuner takes
the tilts and the height as fields.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import sensor, sim, tuning
from jaxsearch.config import (
    ConfigError,
    Params,
    StaticConfig,
    ViewGeometry,
    config_from_dict,
    config_to_dict,
    num_views,
    params_from_dict,
    params_to_dict,
    view_angles,
)
from jaxsearch.params import canonical_params, with_fields
from jaxsearch.policies import RelaxedGreedy
from jaxsearch.reference import ReferenceSearch
from jaxsearch.scene_world import load_world
from jaxsearch.sim.expected import outcome_of_looks
from jaxsearch.sim.relaxed import relaxed_search
from jaxsearch.viewtables import build_view_tables

CONFIG = StaticConfig(voxel_size_m=0.1, max_actions=30)
HEIGHT = 0.95
TILTS = (-0.45, 0.1)  # two tilts: 20 views, other angles than the default three


@pytest.fixture(scope="module")
def high_room():
    """The room at 100 mm, its lines of sight from a camera 0.95 m up."""
    return load_world("room", CONFIG, camera_height_m=HEIGHT)


def _params(tilts=TILTS, height=HEIGHT) -> Params:
    return Params(view=ViewGeometry(tilt_rad=tilts, camera_height_m=height))


def test_view_geometry_checks_its_fields():
    for bad, match in [
        (dict(tilt_rad=()), r"ViewGeometry\.tilt_rad has shape \(0,\)"),
        (dict(tilt_rad=(0.0, 2.0)), r"ViewGeometry\.tilt_rad = .* out of range"),
        (dict(tilt_rad=((0.1, 0.2),)), r"ViewGeometry\.tilt_rad has shape \(1, 2\)"),
        (dict(camera_height_m=0.0), r"ViewGeometry\.camera_height_m = 0\.0 is out of range"),
        (dict(camera_height_m=float("nan")), r"ViewGeometry\.camera_height_m = nan must be"),
    ]:
        with pytest.raises(ConfigError, match=match):
            ViewGeometry(**bad)
    with pytest.raises(ConfigError, match=r"world\.camera_height_m = 11\.0 is out of range"):
        load_world("room", CONFIG, camera_height_m=11.0)
    view = ViewGeometry(tilt_rad=[0.1, -0.2, 0.3])
    assert view.tilt_rad.dtype == np.float32 and view.num_tilts == 3


def test_records_round_trip_and_configs_written_before_the_move_still_load():
    p = _params()
    back = params_from_dict(params_to_dict(p))
    np.testing.assert_array_equal(back.view.tilt_rad, np.float32(TILTS))
    assert back.view.camera_height_m == HEIGHT
    old = config_to_dict(CONFIG)
    old.update(tilt_rad=[math.radians(t) for t in (-20.0, 0.0, 20.0)], camera_height_m=0.72)
    assert config_from_dict(old) == CONFIG
    with pytest.raises(ConfigError, match=r"StaticConfig\.camera_height_m = 0\.9: .*Params\.view"):
        config_from_dict({**old, "camera_height_m": 0.9})


def test_the_view_grid_is_the_pans_by_the_tilts():
    p = _params()
    angles = np.asarray(view_angles(CONFIG, p))
    assert num_views(CONFIG, p) == 20 == len(angles)
    pans = np.float32(CONFIG.pan_rad)
    np.testing.assert_array_equal(angles[:, 0], np.repeat(pans, 2))
    np.testing.assert_array_equal(angles[:, 1], np.tile(np.float32(TILTS), 10))
    traced = jax.jit(lambda t: view_angles(CONFIG, t))(jnp.float32(TILTS))
    np.testing.assert_array_equal(np.asarray(traced), angles)


def test_other_tilts_and_height_take_the_references_decisions(high_room, fresh_seed):
    """60 episodes with two tilts from a camera 0.95 m up: the JAX search and the NumPy
    reference (which reads the same Params.view) take the same views and positions."""
    params = _params()
    key = jax.random.PRNGKey(fresh_seed)
    res = jax.tree.map(np.asarray, sim.run_episodes(key, high_room, CONFIG, params, 60))
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, high_room, CONFIG, params, 60))
    ref = ReferenceSearch(high_room, CONFIG, params)
    agree = 0
    for i in range(60):
        out = ref.replay(draws, i)
        k = int(res.actions[i])
        agree += (
            out.views == res.view_log[i][:k].tolist()
            and out.positions == res.position_log[i][:k].tolist()
            and out.found == bool(res.found[i])
        )
    # float32 against float64 may split a tie at a frustum edge (test_episode's note): all
    # but at most one episode agree
    assert agree >= 59, agree
    assert res.view_log.max() < 20 and res.found.any()


def test_a_run_refuses_a_camera_height_its_world_was_not_built_for(high_room):
    key = jax.random.PRNGKey(0)
    with pytest.raises(ConfigError, match=r"Params\.view\.camera_height_m = 0\.72 but the world"):
        sim.run_episodes(key, high_room, CONFIG, Params(), 2)
    with pytest.raises(ConfigError, match=r"camera_height_m = 0\.95 but .* built for 0\.72"):
        sim.run_episodes(key, load_world("room", CONFIG), CONFIG, _params(), 2)


def test_relaxed_edges_are_hard_forward_and_tend_to_hard_when_soft(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    pts = jnp.asarray(rng.uniform([-3, -3, -1], [3, 3, 4], (4000, 3)), jnp.float32)
    vis = jnp.asarray(rng.random(4000) < 0.8)
    rise = jnp.asarray(rng.uniform(-1, 1, 4000), jnp.float32)
    prof, fov = Params().model, (math.radians(66), math.radians(50))
    hard = np.asarray(sensor.detection_probability(pts, vis, prof, *fov, rise))
    st, inside = sensor.detection_probability_relaxed(
        pts, vis, prof, *fov, rise, None, "straight_through", 30.0
    )
    np.testing.assert_array_equal(np.asarray(st), hard)
    np.testing.assert_array_equal(np.asarray(inside), (hard > 0).astype(np.float32))
    gaps = []
    for s in (10.0, 100.0, 1000.0):
        soft = sensor.detection_probability_relaxed(pts, vis, prof, *fov, rise, None, "soft", s)
        gaps.append(float(np.mean(np.abs(np.asarray(soft[0]) - hard))))
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 0.01 * hard.mean()


def test_straight_through_edges_keep_the_hard_search(high_room, fresh_seed):
    """The relaxed search's expected outcome with straight-through edges is the one with hard
    edges, bit for bit (the forward pass is the hard search), yet the tilts get a gradient."""
    params = canonical_params(_params())
    eps = jnp.arange(6, dtype=jnp.int32)
    key = jax.random.PRNGKey(fresh_seed)
    hard = sim.relaxed_traced(key, high_room, params, eps, CONFIG, policy=RelaxedGreedy(0.5))
    edged = RelaxedGreedy(0.5, edge_sharpness=25.0)
    st = sim.relaxed_traced(key, high_room, params, eps, CONFIG, policy=edged)
    for a, b in zip(jax.tree.leaves(hard), jax.tree.leaves(st), strict=True):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()

    def found(tilts):
        prm = with_fields(params, {"view.tilt_rad": tilts})
        return jnp.mean(sim.relaxed_traced(key, high_room, prm, eps, CONFIG, policy=edged).p_found)

    grad = np.asarray(jax.grad(found)(jnp.float32(TILTS)))
    assert np.isfinite(grad).all() and np.abs(grad).max() > 0


def test_view_geometry_gradients_equal_finite_differences(high_room, fresh_seed):
    """Soft mode (temperature 0.5, soft edges of sharpness 20), 8 episodes, a random point of
    (two tilts, camera height): d objective / d x equals central finite differences (step
    1e-3 rad or m) of the same relaxed search along the same hard decisions, within 3% of the
    largest sensitivity."""
    rng = np.random.default_rng(fresh_seed)
    policy = RelaxedGreedy(0.5, "soft", edge_sharpness=20.0)
    base = canonical_params(_params())
    draws = sim.draw_episodes(jax.random.PRNGKey(fresh_seed), high_room, CONFIG, base, 8)
    n = 8

    def value(x, actions=None):
        prm = with_fields(base, {"view.tilt_rad": x[:2], "view.camera_height_m": x[2]})
        tables = build_view_tables(high_room, CONFIG, prm.model, prm.view, policy.edges)
        final, look_b, times, dists, taken, _ = relaxed_search(
            draws, high_room, tables, CONFIG, prm, sim.DEFAULT_OPTIONS, policy, actions
        )
        out = jax.vmap(outcome_of_looks)(jnp.arange(n), look_b, times, dists, final.actions)
        return jnp.mean(out.p_found - out.all_time_s / 3600.0), taken

    x0 = jnp.asarray(
        [rng.uniform(-0.6, -0.2), rng.uniform(0.0, 0.4), rng.uniform(0.9, 1.0)], jnp.float32
    )
    grad = np.asarray(jax.jit(jax.grad(lambda x: value(x)[0]))(x0))
    taken = jax.jit(value)(x0)[1]
    along = jax.jit(lambda x: value(x, taken)[0])
    fd = np.zeros(3)
    for i in range(3):
        step = jnp.zeros(3).at[i].set(1e-3)
        fd[i] = (float(along(x0 + step)) - float(along(x0 - step))) / 2e-3
    assert np.isfinite(grad).all() and np.abs(fd).max() > 0
    assert np.abs(grad - fd).max() <= 0.03 * np.abs(fd).max() + 1e-6, (grad, fd)


def test_the_tuner_takes_the_tilts_and_the_height(high_room, tmp_path):
    params = _params()
    edged = RelaxedGreedy(0.5, edge_sharpness=20.0)
    fields = ("view.tilt_rad[1]", "view.camera_height_m")
    res = tuning.tune(
        high_room, CONFIG, params, fields, episodes=8, steps=2, learning_rate=0.05,
        policy=edged, record=tmp_path / "tune.json", progress=False,
    )  # fmt: skip
    assert [r["step"] for r in res.steps] == [0, 1]
    first = res.steps[0]
    assert first["view.tilt_rad[1]"] == pytest.approx(TILTS[1], abs=1e-6)
    assert first["view.camera_height_m"] == pytest.approx(HEIGHT, abs=1e-6)
    assert all(math.isfinite(r["objective"]) and r["grad_norm"] > 0 for r in res.steps)
    moved = res.last.view
    assert float(moved.tilt_rad[0]) == pytest.approx(TILTS[0])  # untouched
    assert float(moved.tilt_rad[1]) != pytest.approx(TILTS[1], abs=1e-7)
    with pytest.raises(ConfigError, match=r"needs the detection edges relaxed"):
        tuning.tune(high_room, CONFIG, params, fields, episodes=2, steps=1, progress=False)
    with pytest.raises(ConfigError, match=r"has 2 tilts; allowed view\.tilt_rad\[0\.\.1\]"):
        tuning.tune(
            high_room, CONFIG, params, ("view.tilt_rad[2]",), episodes=2, steps=1,
            policy=edged, progress=False,
        )  # fmt: skip
