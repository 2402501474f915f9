"""Rendered-mode episodes: a frame per look, the recognizer decides, the planner is unchanged."""

import dataclasses
import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import belief, planner, reference, rendered, sim
from jaxsearch.attention.projection import voxel_saliency
from jaxsearch.calibration import rendered_params
from jaxsearch.config import AttentionParams, ConfigError, ExecOptions, StaticConfig
from jaxsearch.params import canonical_params
from jaxsearch.recognizer import TARGET_EDGE_M, RecognizerConfig
from jaxsearch.rendered import RenderedSearch
from jaxsearch.scene_world import voxelize
from jaxsearch.scenes import load
from jaxsearch.world import camera_height, target_clearance


@pytest.fixture(scope="module")
def search():
    config = StaticConfig(max_actions=14)
    return RenderedSearch(load("office1"), config, options=ExecOptions(slots=8))


@pytest.fixture(scope="module")
def run(search, module_seed):
    params = rendered_params()
    key = jax.random.key(module_seed)
    return key, params, search.run(key, params, 16)


def test_rendered_episodes_follow_the_abstract_planner_until_a_detection(search, run):
    key, params, rendered = run
    config, world = search.config, search.world
    tables = sim.view_tables(world, config, params)
    ids = jnp.arange(16, dtype=jnp.int32)
    prm = canonical_params(params)
    options = search.options
    abstract = sim.run_with_tables(
        key, world, tables, prm, ids, config, options, search.policy, search.candidates
    )
    for name in ("start_position", "target_index", "target_yaw"):
        np.testing.assert_array_equal(getattr(rendered, name), getattr(abstract, name))
    for i in range(16):
        n = int(min(rendered.actions[i], abstract.actions[i]))
        np.testing.assert_array_equal(rendered.view_log[i, :n], abstract.view_log[i, :n])
        np.testing.assert_array_equal(rendered.position_log[i, :n], abstract.position_log[i, :n])
    assert np.all(np.asarray(rendered.actions) >= 1)
    ended = np.asarray(rendered.found) | (np.asarray(rendered.actions) == config.max_actions)
    assert ended.all()
    assert np.all(np.isfinite(np.asarray(rendered.final_p_out)))


def test_a_found_episode_saw_the_target_in_its_last_frame(search, run):
    """Every found episode's re-rendered last look detects; it is on the target unless the
    search recorded a false alarm, which is rare (about 1% of found episodes in office1:
    docs/rendered.md; at most 2 of the found here, a chance below 1e-3 at a rate of 2%)."""
    _, _, rendered = run
    verdict, on_target = search.last_look(rendered, rendered_params())
    found = np.nonzero(np.asarray(rendered.found))[0]
    assert found.size >= 1  # about 40% are found in 14 looks: all 16 missing is ~1e-4
    assert np.asarray(verdict.detected)[found].all()
    false_alarm = np.asarray(search.false_alarms(rendered))[found]
    np.testing.assert_array_equal(np.asarray(on_target)[found], ~false_alarm)
    assert false_alarm.sum() <= 2
    for i in found[~false_alarm]:
        look = int(rendered.actions[i]) - 1
        centre = np.asarray(search.world.admissible_centers[rendered.target_index[i]])
        cam = np.asarray(search.world.positions[rendered.position_log[i, look]])
        dist = np.linalg.norm(centre - np.r_[cam, camera_height(search.world)])
        assert abs(float(verdict.distance_m[i]) - dist) < 0.25


def test_the_search_records_false_alarms_as_a_re_rendered_last_look_sees_them(fresh_seed):
    """A recognizer lax enough to fire on office textures: each detection that the search
    records as a false alarm is one whose re-rendered last look is not on the target."""
    lax = RecognizerConfig(threshold=0.3, min_relative_contrast=0.0, max_depth_spread_m=1.0)
    search = RenderedSearch(
        load("office1"), StaticConfig(max_actions=4), recognizer_config=lax,
        options=ExecOptions(slots=8),
    )  # fmt: skip
    res = search.run(jax.random.key(fresh_seed), rendered_params(), 8)
    verdict, on_target = search.last_look(res, rendered_params())
    found = np.asarray(res.found)
    assert found.sum() >= 6  # a look that sees any texture fires
    np.testing.assert_array_equal(np.asarray(verdict.detected)[found], True)
    want = found & ~np.asarray(on_target)
    np.testing.assert_array_equal(search.false_alarms(res), want)
    assert want.any()  # most of these detections are of textures, not of the target


def test_targets_are_drawn_where_the_cube_fits(search, run, fresh_seed):
    _, _, rendered = run
    fits = target_clearance(search.world, TARGET_EDGE_M / 2)
    assert fits[np.asarray(rendered.target_index)].all()
    # brute force on random admissible voxels: no occupied voxel centre within the swept cube
    occ = np.asarray(search.world.occupancy)
    vs = search.world.voxel_size
    centres = np.stack(np.nonzero(occ), -1)
    rng = np.random.default_rng(fresh_seed)
    half = TARGET_EDGE_M / 2
    for a in rng.choice(search.world.num_admissible, 200, replace=False):
        c = np.array(np.unravel_index(int(search.world.admissible_index[a]), occ.shape))
        delta = np.abs(centres - c) * vs
        near = (delta[:, 0] <= half * np.sqrt(2) + 1e-9) & (delta[:, 1] <= half * np.sqrt(2) + 1e-9)
        near &= delta[:, 2] <= half + 1e-9
        z = float(search.world.admissible_centers[a, 2])
        assert fits[a] == (not near.any() and z >= half), a


def test_the_belief_lives_only_where_the_target_fits(search, fresh_seed):
    """The search's world keeps exactly the admissible voxels where the cube fits (the rule
    that draws the targets), so no prior, miss or saliency update gives mass to any other
    voxel: every state of a traced search with attention on, scattered onto the grid, is zero
    off that set, and still sums to one with p_out."""
    full = voxelize(search.scene, search.config)
    fits = target_clearance(full, TARGET_EDGE_M / 2)
    np.testing.assert_array_equal(search.world.admissible_index, full.admissible_index[fits])
    np.testing.assert_array_equal(search.world.visible, full.visible[:, fits])
    assert 0 < search.world.num_admissible < full.num_admissible
    old = RenderedSearch(search.scene, search.config, world=full, support="admissible")
    assert old.world.num_admissible == full.num_admissible  # the model before, for ablations
    off = np.ones(int(np.prod(full.shape)), bool)
    off[np.asarray(full.admissible_index)[fits]] = False
    params = rendered_params().replace(attention=AttentionParams(enabled=True))
    draws = sim.draw_ids(
        jax.random.key(fresh_seed), search.world, search.config, canonical_params(params),
        np.arange(1, dtype=np.int32), search.candidates,
    )  # fmt: skip
    trace = search.trace(jax.tree.map(lambda x: x[0], draws), params)
    for state in trace:
        grid = np.asarray(belief.to_grid(state["p"], search.world.admissible_index, full.shape))
        assert grid.ravel()[off].max() == 0.0
        assert abs(float(state["p"].sum()) + float(state["p_out"]) - 1.0) < 1e-4
    with pytest.raises(ConfigError, match="support"):
        RenderedSearch(search.scene, search.config, world=full, support="everywhere")


@functools.cache
def _frame_of(search):
    """``search._frame``, jitted once per search (the tests below render many frames)."""
    return jax.jit(search._frame)


_saliency = jax.jit(voxel_saliency, static_argnums=5)


def _look_at(search, target, min_pixels=100):
    """A frame (and its geom ids) of ``target`` (admissible index) from the first candidate
    position 1.5-4 m away whose view of it shows at least ``min_pixels`` of the cube."""
    w, cz = search.world, camera_height(search.world)
    centre = np.asarray(w.admissible_centers[target])
    for p in range(w.num_positions):
        d = centre - np.r_[np.asarray(w.positions[p]), cz]
        if not 1.5 < np.linalg.norm(d) < 4.0:
            continue
        pan = np.arctan2(d[1], d[0]) - float(w.position_yaw[p])
        tilt = np.arctan2(d[2], np.hypot(d[0], d[1]))
        frame, geoms = _frame_of(search)(
            jnp.int32(p), jnp.float32(pan), jnp.float32(tilt), jnp.int32(target), jnp.float32(0.3)
        )
        mask = np.asarray(geoms) == search.renderer.target_geom
        if mask.sum() >= min_pixels:
            return frame, mask
    return None


@pytest.mark.parametrize("where", ["table", pytest.param("floor", marks=pytest.mark.slow)])
def test_salient_target_pixels_raise_the_target_voxel_by_the_surface_rule(
    search, where, fresh_seed
):
    """Rendered frames of the cube on a table top or on the floor (8 targets of a fresh seed),
    with exactly the cube's pixels salient.  The surface rule raises, in every frame, a voxel
    whose cube overlaps the target's (a centre within the half edge's horizontal diagonal plus
    half a voxel diagonal of the target's centre: a cube partly hidden shows only faces whose
    pixels may point past its centre), and in at least 6 of the 8 frames the target's voxel or
    one of its 26 neighbours (the cube's faces sit between voxels; about 1 frame in 100 of
    office1 misses that, all of them partly hidden cubes); a pixel's own voxel (the point rule)
    never lands within 1.5 voxels of the centre, a face away.  The JAX projection equals the
    NumPy reference's on the first frame with random saliency values."""
    w = search.world
    z = np.asarray(w.admissible_centers)[:, 2]
    rng = np.random.default_rng(fresh_seed)
    pool = np.flatnonzero(z > 0.5 if where == "table" else z < 0.3)
    viewed = ((int(t), s) for t in rng.permutation(pool)[:80] if (s := _look_at(search, int(t))))
    shots = list(itertools.islice(viewed, 8))
    assert len(shots) == 8
    centres = np.asarray(w.admissible_centers)
    half = TARGET_EDGE_M / 2
    overlap = half * np.sqrt(2) + w.voxel_size * np.sqrt(3) / 2
    neighbours = 0
    for target, (frame, mask) in shots:
        salient = jnp.asarray(mask, jnp.float32)
        near = {}
        for rule, h in (("surface", half), ("point", None)):
            raised = np.flatnonzero(np.asarray(_saliency(frame, salient, w, 0.0, 5.0, h)))
            gaps = np.linalg.norm(centres[raised] - centres[target], axis=1)
            near[rule] = gaps.min() if raised.size else np.inf  # the point rule may raise none
        assert near["surface"] <= overlap + 1e-4, (target, near)
        assert near["point"] > w.voxel_size * 1.5, (target, near)
        neighbours += near["surface"] <= w.voxel_size * np.sqrt(3) + 1e-4
    assert neighbours >= 6, neighbours
    target, (frame, mask) = shots[0]
    # against the NumPy reference, pixel by pixel, where float32 and float64 cannot disagree
    # (a rendered wall or table face lies on a voxel boundary: those pixels are left out)
    from jaxsearch.attention.projection import pixel_voxels

    geo = (
        np.asarray(frame.depth), np.asarray(frame.intrinsics),
        np.asarray(frame.cam_pos, np.float64), np.asarray(frame.cam_axes, np.float64),
        w.shape, np.asarray(w.origin, np.float64), w.voxel_size, np.asarray(w.admissible_index),
    )  # fmt: skip
    want, edge = reference.pixel_voxels(*geo, 5.0, TARGET_EDGE_M / 2)
    got = np.asarray(pixel_voxels(frame, w, 5.0, TARGET_EDGE_M / 2))
    assert (~edge).sum() > mask.size // 2
    np.testing.assert_array_equal(got[~edge], want[~edge])
    values = np.where(edge, 0.0, rng.uniform(0.0, 1.0, mask.shape)).astype(np.float32)
    mine = np.asarray(voxel_saliency(frame, jnp.asarray(values), w, 1.0, 5.0, TARGET_EDGE_M / 2))
    theirs = reference.voxel_saliency(
        mask.shape, geo[0], *geo[1:4], values, *geo[4:], 1.0, 5.0, TARGET_EDGE_M / 2
    )
    np.testing.assert_allclose(mine, theirs, atol=1e-6)


def test_rendered_run_rejects_bad_input(search):
    params = rendered_params()
    with pytest.raises(ConfigError, match="num_episodes"):
        search.run(jax.random.key(0), params, 0)
    with pytest.raises(ConfigError, match="d_max_m"):
        search.run(
            jax.random.key(0),
            params.replace(model=dataclasses.replace(params.model, d_max_m=9.0)),
            4,
        )


def test_frame_counts_are_checked(search):
    scene, config = search.scene, search.config
    for kwargs, field in (
        ({"frames_per_iteration": 0}, "frames_per_iteration"),
        ({"frames_per_iteration": 4, "frames_per_batch": 5}, "frames_per_batch"),
        ({"frames_per_batch": 2.5}, "frames_per_batch"),
    ):
        with pytest.raises(ConfigError, match=field):
            RenderedSearch(scene, config, world=search.world, options=ExecOptions(**kwargs))
    made = RenderedSearch(
        scene, config, world=search.world, options=ExecOptions(frames_per_iteration=6)
    )
    assert made.options.frames_per_batch == min(6, rendered.default_frames_per_batch())
    assert made.options.frames_per_iteration == 6


def test_rendered_search_takes_compact_tables_on_a_cpu(search):
    """On a CPU "auto" resolves to compact tables (few episodes per position in rendered mode),
    whatever the slots; a given layout or a Pallas kernel's dense tables are kept.  The first
    test of this file checks that the decisions are those of the abstract run on dense tables."""
    on_cpu = jax.default_backend() == "cpu"
    assert search.options.view_layout == ("sparse" if on_cpu else "auto")
    tables = search._prepare(rendered_params())[1]
    assert isinstance(tables, planner.SparseViewTables) == on_cpu
    for slots in (1, 8, 4096):
        got = rendered.rendered_options(ExecOptions(slots=slots))
        assert got.view_layout == ("sparse" if on_cpu else "auto")
    assert rendered.rendered_options(ExecOptions(view_layout="dense")).view_layout == "dense"
    kernel = ExecOptions(score_kernel="pallas_interpret")
    assert rendered.rendered_options(kernel).view_layout == "auto"


def test_a_search_program_loaded_from_disk_gives_the_same_episodes(search, run, tmp_path):
    """The ``jaxsearch`` command keeps rendered search programs on disk
    (jaxsearch.program_cache): a run through the stored program, in this process and after
    loading it again, equals the traced run field by field."""
    from jaxsearch import disk_cache, program_cache

    key, params, want = run
    disk_cache.enable(tmp_path)
    program_cache._LOADED.clear()
    try:
        first = search.run(key, params, 16)
        program_cache._LOADED.clear()  # as in a new process: read from disk
        again = search.run(key, params, 16)
    finally:
        disk_cache.disable()
        program_cache._LOADED.clear()
    assert len(list((tmp_path / "programs").iterdir())) == 1
    for got in (first, again):
        for w, g in zip(jax.tree.leaves(want), jax.tree.leaves(got), strict=True):
            np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
