"""What depth frames map (jaxsearch.depth_map) and rendered unknown-boundary search."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import boundaries, depth_map, geometry, sim
from jaxsearch.calibration import rendered_params
from jaxsearch.config import ExecOptions, StaticConfig
from jaxsearch.frame import Frame
from jaxsearch.recognizer import TARGET_EDGE_M
from jaxsearch.reference import boundaries as ref_b
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scenes import load

FREE, OCCUPIED = boundaries.FREE, boundaries.OCCUPIED


def _frame(depth, intr, cam, axes) -> Frame:
    depth = jnp.asarray(depth, jnp.float32)
    return Frame(jnp.zeros(depth.shape + (3,)), depth, jnp.asarray(intr, jnp.float32),
                 jnp.asarray(cam, jnp.float32), jnp.asarray(axes, jnp.float32))  # fmt: skip


def test_a_ray_to_a_wall_carves_the_voxels_before_it_and_marks_the_wall():
    """Hand-derived: one pixel on the optical axis, 0.1 m voxels, the camera at x = 0.05 m
    facing +x, depth 2 m: voxels 0..19 of its row free, voxel 20 (the surface at x = 2.05 m)
    occupied, nothing else; past the 5 m range a surface carves up to the range only."""
    shape, axes = (80, 3, 3), geometry.camera_axes(0.0, 0.0, 0.0)
    cam = (0.05, 0.15, 0.15)
    got = np.asarray(depth_map.frame_map(_frame([[2.0]], (1, 1, 0.5, 0.5), cam, axes), shape,
                                         jnp.zeros(3), 0.1, 5.0)).reshape(shape)  # fmt: skip
    want = np.zeros(shape, np.uint8)
    want[:20, 1, 1] = FREE
    want[20, 1, 1] = OCCUPIED
    np.testing.assert_array_equal(got, want)
    far = np.asarray(depth_map.frame_map(_frame([[7.0]], (1, 1, 0.5, 0.5), cam, axes), shape,
                                         jnp.zeros(3), 0.1, 5.0)).reshape(shape)  # fmt: skip
    assert (far == OCCUPIED).sum() == 0
    assert (far[:, 1, 1] == FREE).sum() == 51  # the last sample t = 4.975 m: x = 5.025, voxel 50
    none = depth_map.frame_map(_frame([[np.nan]], (1, 1, 0.5, 0.5), cam, axes), shape,
                               jnp.zeros(3), 0.1, 5.0)  # fmt: skip
    assert int(jnp.sum(none)) == 0


def test_frame_map_matches_the_ray_by_ray_reference(fresh_seed):
    """Random poses and depths (some unknown, some past the range) in a 2 x 2 x 1 m grid: the
    jitted map equals the float64 reference but for samples on a voxel face (under 0.5%)."""
    rng = np.random.default_rng(fresh_seed)
    shape, vs, origin = (40, 40, 20), 0.05, np.array([-1.0, -1.0, 0.0])
    fmap = jax.jit(depth_map.frame_map, static_argnums=(1, 3, 4))
    for _ in range(3):
        h, w = 12, 16
        intr = (rng.uniform(10, 20), rng.uniform(10, 20), w / 2, h / 2)
        depth = rng.uniform(0.1, 2.5, (h, w))
        depth[rng.random((h, w)) < 0.1] = np.nan
        cam = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 0.8])
        axes = np.asarray(geometry.camera_axes(*rng.uniform(-np.pi, np.pi, 2), 0.0))
        got = np.asarray(fmap(_frame(depth, intr, cam, axes), shape, origin, vs, 2.0))
        want = ref_b.frame_map(depth, intr, cam, axes, shape, origin, vs, 2.0)
        marked = (got > 0) | (want > 0)
        assert marked.sum() > 200
        assert (got != want).sum() <= 0.005 * marked.sum()


@pytest.fixture(scope="module")
def unknown_search():
    config = StaticConfig(max_actions=8, boundaries="unknown", primary_scan_looks=3)
    return RenderedSearch(load("office1"), config, options=ExecOptions(slots=2))


def test_rendered_looks_map_the_true_occupancy(unknown_search):
    """A rendered look's map in office1 agrees with the voxelized truth: what it marks free
    is free, what it marks occupied occupied (to 2%: a ray through the free part of a voxel a
    geom only grazes), and the target cube is not in it (the map is of the environment)."""
    s = unknown_search
    occ = np.asarray(s.world.occupancy).reshape(-1)
    look_map = jax.jit(s.look_map)
    marked = 0
    for pos, pan in ((0, 0.0), (1, 1.5), (2, -2.0)):
        m = np.asarray(look_map(sim.Look(jnp.int32(pos), jnp.float32(pan), jnp.float32(-0.2),
                                         jnp.int32(0))))  # fmt: skip
        free, hit = m == FREE, m == OCCUPIED
        assert free.sum() > 1000 and hit.sum() > 100
        assert (~occ[free]).mean() > 0.98 and occ[hit].mean() > 0.98
        marked += free.sum()
    assert marked > 10000


def test_rendered_unknown_search_grows_its_region_as_the_oracle_and_keeps_its_mass(
    unknown_search, fresh_seed
):
    """One rendered unknown-boundary episode, decision by decision: its first looks are its
    primary scan's; the map and the region only grow; each region is the oracle's growth of
    the episode's own map (known free voxels within the visited spheres connected to a visited
    camera); sum p + p_out = 1; and every move goes where the oracle's known floor reached."""
    s = unknown_search
    prm = rendered_params()
    key = jax.random.key(fresh_seed)
    draws = jax.tree.map(lambda x: x[0], sim.draw_episodes(key, s.world, s.config, prm, 1))
    trace = s.trace(draws, prm)
    oracle = ref_b.ReferenceUnknownSearch(
        s.world, s.config, prm, TARGET_EDGE_M / 2, lines_of_sight=False
    )
    pos = int(draws.start_position)
    first = boundaries.start(s.world, s.config, prm, pos)
    known, region = np.asarray(first.known), np.asarray(first.region)
    scan = oracle.scan[pos]
    assert [int(st["moved_now"]) for st in trace[: len(scan)]] == [0] * min(len(scan), len(trace))
    visited = [pos]
    for step in trace:
        new_known, new_region = step["known_map"], step["region"]
        assert ((new_known > 0) | (known == 0)).all()  # known stays known
        assert (new_region | ~region).all()  # the region only grows
        if step["moved_now"]:
            there = int(step["position"])
            assert np.isfinite(oracle.travel_from(known, pos)[there])
            pos = there
            visited.append(pos)
        np.testing.assert_array_equal(new_region, oracle.grow(new_known, region, visited))
        assert float(step["p"].sum() + step["p_out"]) == pytest.approx(1.0, abs=1e-5)
        known, region = new_known, new_region
    assert int(trace[-1]["actions"]) == s.config.max_actions or trace[-1]["found"]
