"""Study placement (jaxsearch.sim.placement): sites and draws against the NumPy reference, the
invariants of the draws, the paper-like offices, and runs that use it."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import reference, sim
from jaxsearch.config import ConfigError, Params, StaticConfig
from jaxsearch.rendered import belief_world, target_support
from jaxsearch.scene_world import build_world, load_world, voxelize
from jaxsearch.scenes import load
from jaxsearch.scenes.generate import office_with_target
from jaxsearch.scenes.make_builtin import OFFICES
from jaxsearch.scenes.procedural import SALIENT
from jaxsearch.sim.placement import StudySites, study_pick, study_sites
from jaxsearch.target import TARGET_EDGE_M
from jaxsearch.world import target_clearance

HALF = TARGET_EDGE_M / 2
CONFIG = StaticConfig(placement="study", max_actions=20)


@pytest.fixture(scope="module")
def office4():
    return belief_world(voxelize(load("office4"), CONFIG))


def _reference_sites(world, fits, config):
    return reference.study_sites(
        np.asarray(world.occupancy),
        np.asarray(world.origin, np.float64),
        world.voxel_size,
        np.asarray(world.admissible_index),
        fits,
        np.asarray(world.positions, np.float64),
        np.asarray(world.visible),
        HALF,
        config.study_wall_gap_m,
        config.robot_radius_m,
    )


def _angle_gap(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def test_sites_equal_the_reference_in_a_random_office(fresh_seed):
    """Every site, its class and its facing, against the voxel-by-voxel reference, in a random
    3.5 x 3 m office (furniture, distractors) of a fresh seed, redrawn as the generator does
    where a layout leaves the robot no floor (:func:`office_with_target`)."""
    spec, _ = office_with_target(fresh_seed, (3.5, 3.0), CONFIG)
    world = build_world(spec, CONFIG)
    fits = target_clearance(world, HALF)
    sites = study_sites(world, CONFIG, fits)
    ref_index, ref_facing, ref_top = _reference_sites(world, fits, CONFIG)
    np.testing.assert_array_equal(np.asarray(sites.index), ref_index)
    assert int(sites.num_top) == ref_top
    # float32 facings of float64 angles
    assert _angle_gap(sites.facing, ref_facing).max() < 1e-5


def test_sites_rest_on_a_surface_in_the_offices(office4):
    """Every site is a voxel where the cube fits, resting on what is under it: a top's cube
    bottom lies within a voxel of an obstacle's top, a floor site's within a voxel of z = 0,
    nothing is over a floor site, and both classes exist in a paper-like office."""
    w = office4
    sites = study_sites(w, CONFIG)
    idx = np.asarray(sites.index)
    nt = int(sites.num_top)
    assert 0 < nt < len(idx)
    assert target_support(w)[idx].all()
    occ = np.asarray(w.occupancy)
    i, j, k = np.unravel_index(np.asarray(w.admissible_index)[idx], occ.shape)
    z = np.asarray(w.admissible_centers)[idx, 2]
    bottom = z - HALF
    vs = w.voxel_size
    assert np.all(bottom[nt:] >= 0) and np.all(bottom[nt:] < vs)
    for n in range(nt):  # the obstacle under a top's centre ends within a voxel of its bottom
        under = np.flatnonzero(occ[i[n], j[n], : k[n]])
        top_z = float(w.origin[2]) + (under[-1] + 1) * vs
        assert 0 <= bottom[n] - top_z < vs
    assert not any(occ[i[n], j[n], k[n] + 1 :].any() for n in range(nt, len(idx)))


def test_study_pick_equals_the_reference(fresh_seed):
    """The class, site and yaw of study draws from fresh uniforms, in site sets with both
    classes, tops alone and floor alone, against the reference."""
    rng = np.random.default_rng(fresh_seed)
    for num_top, num_floor in ((7, 13), (5, 0), (0, 9), (1, 1)):
        k = num_top + num_floor
        sites = StudySites(
            index=jnp.asarray(rng.permutation(1000)[:k], jnp.int32),
            facing=jnp.asarray(rng.uniform(-np.pi, np.pi, k), jnp.float32),
            num_top=jnp.int32(num_top),
        )
        share, spread = float(rng.uniform(0, 1)), float(rng.uniform(0, np.pi))
        u = rng.uniform(0, 1, (3, 200)).astype(np.float32)
        idx, yaw = jax.jit(study_pick, static_argnums=(1, 2))(sites, share, spread, *u)
        facing = np.asarray(sites.facing, np.float64)
        ref = [
            reference.study_pick(np.asarray(sites.index), facing, num_top, share, spread, *col)
            for col in u.T
        ]
        np.testing.assert_array_equal(np.asarray(idx), [r[0] for r in ref])
        assert _angle_gap(yaw, [r[1] for r in ref]).max() < 1e-5
        assert np.all((np.asarray(yaw) >= -np.pi) & (np.asarray(yaw) < np.pi))


def test_study_draws_keep_the_protocol(office4, fresh_seed):
    """Episode draws with study placement: each target is a site, its yaw within the spread of
    the site's facing, findable; the share of tops among draws whose first try is findable
    follows study_top_share (a binomial 5-sigma band); the same seed draws the same."""
    sites = study_sites(office4, CONFIG)
    key = jax.random.PRNGKey(fresh_seed)
    n = 400
    ids = jnp.arange(n, dtype=jnp.int32)
    draw = jax.jit(sim.draw_ids, static_argnames=("config",))
    prm = Params()
    d = draw(key, office4, CONFIG, prm, ids, sites)
    again = draw(key, office4, CONFIG, prm, ids, sites)
    jax.tree.map(np.testing.assert_array_equal, d, again)
    index = np.asarray(sites.index)
    where = {int(v): s for s, v in enumerate(index)}
    pos = np.array([where[int(t)] for t in np.asarray(d.target_index)])
    gap = _angle_gap(d.target_yaw, np.asarray(sites.facing)[pos])
    assert gap.max() <= CONFIG.study_yaw_spread_rad + 1e-5
    assert np.asarray(d.findable).mean() > 0.9
    one_try = StaticConfig(placement="study", max_actions=20, placement_tries=1)
    first = draw(key, office4, one_try, prm, ids, sites)
    on_top = np.asarray([where[int(t)] < int(sites.num_top) for t in first.target_index])
    share = CONFIG.study_top_share
    assert abs(on_top.mean() - share) < 5 * math.sqrt(share * (1 - share) / n)


def test_study_placement_needs_sites_and_valid_settings(office4):
    """placement "study" without sites, and study settings out of range, are one-line errors
    naming the field."""
    with pytest.raises(ConfigError, match="StudySites"):
        sim.draw_ids(jax.random.PRNGKey(0), office4, CONFIG, Params(), jnp.arange(2), None)
    for field, value in (
        ("study_top_share", 1.5),
        ("study_yaw_spread_rad", -0.1),
        ("study_wall_gap_m", -1.0),
        ("placement", "random"),
    ):
        with pytest.raises(ConfigError, match=f"StaticConfig.{field}"):
            StaticConfig(**{field: value})


def test_abstract_run_with_study_placement(coarse_config):
    """An abstract run with study placement puts every target on a site of its world, and a
    second run with the same seed gives the same rows."""
    config = StaticConfig(voxel_size_m=0.1, max_actions=10, placement="study")
    world = load_world("room", config)
    res = sim.run_episodes(jax.random.PRNGKey(3), world, config, Params(), 16)
    sites = study_sites(world, config)
    assert np.isin(np.asarray(res.target_index), np.asarray(sites.index)).all()
    again = sim.run_episodes(jax.random.PRNGKey(3), world, config, Params(), 16)
    jax.tree.map(np.testing.assert_array_equal, res, again)


@pytest.mark.parametrize("name", [f"office{i}" for i in range(4, 10)])
def test_paperlike_offices(name):
    """office4-9: 4 x 4 to 5 x 5 m, with furniture, distractors (one salient at least) and
    study sites of both classes, loadable by name."""
    scene = load(name)
    _, (w, d) = OFFICES[name]
    assert 4.0 <= w <= 5.0 and 4.0 <= d <= 5.0
    assert np.allclose(np.subtract(scene.region_hi, scene.region_lo)[:2], (w, d))
    distractors = [g for g in scene.obstacles if g.name.startswith("distractor")]
    assert len(distractors) >= 2
    salient = [np.asarray(c, np.float32) for c in SALIENT]
    assert any(any(np.allclose(g.rgba, c, atol=1e-3) for c in salient) for g in distractors)
    assert any(g.name.startswith(("desk", "table", "cabinet")) for g in scene.obstacles)
    world = belief_world(voxelize(scene, CONFIG))
    sites = study_sites(world, CONFIG)
    assert 0 < int(sites.num_top) < sites.num_sites
