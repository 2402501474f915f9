import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import planner, reference, sim, tile_kernel, world
from jaxsearch.config import ConfigError, ExecOptions, Params


def opts(tile: int, precision: str = "highest", kernel: str = "xla") -> ExecOptions:
    return ExecOptions(score_tile=tile, score_precision=precision, score_kernel=kernel)


def test_geodesic_distance_matches_dijkstra_on_random_maps(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    for _ in range(3):
        free = rng.random((30, 25)) > 0.25
        src = np.argwhere(free)[rng.choice(free.sum(), 3, replace=False)]
        got = np.asarray(world.geodesic_distance_field(jnp.asarray(free), jnp.asarray(src), 0.05))
        for s, g in zip(src, got, strict=True):
            want = reference.dijkstra(free, tuple(s), 0.05)
            assert np.array_equal(np.isfinite(g), np.isfinite(want))
            fin = np.isfinite(want)
            np.testing.assert_allclose(g[fin], want[fin], rtol=1e-5, atol=1e-5)


def test_geodesic_goes_around_a_wall_not_through_it():
    free = np.ones((40, 40), bool)
    free[20, :35] = False  # a wall with a gap at y >= 35
    d = np.asarray(world.geodesic_distance_field(jnp.asarray(free), jnp.array([[10, 5]]), 0.1))[0]
    straight = 0.1 * 20  # (10,5) -> (30,5)
    assert d[30, 5] > straight + 4.0  # must detour through the gap
    assert math.isfinite(d[30, 5])
    free[20, :] = False  # closed wall: unreachable
    d = np.asarray(world.geodesic_distance_field(jnp.asarray(free), jnp.array([[10, 5]]), 0.1))[0]
    assert np.isinf(d[30, 5]) and np.isinf(d[20, 5])


def _tables(kind, world, config, params):
    build = {"dense": planner.build_view_tables, "sparse": planner.build_sparse_view_tables}
    return build[kind](world, config, params.model, params.view)


def test_sparse_tables_hold_exactly_the_dense_entries(
    coarse_room, coarse_config, params, fresh_seed
):
    dense = planner.build_view_tables(coarse_room, coarse_config, params.model, params.view)
    sparse = planner.build_sparse_view_tables(coarse_room, coarse_config, params.model, params.view)
    a, v = coarse_room.num_admissible, dense.num_views
    np.testing.assert_array_equal(np.asarray(sparse.union()), np.asarray(dense.union()))
    for j in range(dense.num_positions):
        np.testing.assert_array_equal(
            np.asarray(sparse.b_position(j)), np.asarray(dense.b_position(j))
        )
        idx, val = np.asarray(sparse.index[j]), np.asarray(sparse.value[j])
        row_view = np.asarray(sparse.row_view[j])
        real = idx < a
        assert np.all(val[real] > 0) and np.all(val[~real] == 0)  # only b > 0 is stored
        assert set(np.unique(row_view)) <= set(range(v + 1))
        for view in range(v):  # each view's voxels once, in its own rows
            mine = idx[row_view == view]
            mine = mine[mine < a]
            assert len(np.unique(mine)) == len(mine)
            want = np.flatnonzero(np.asarray(dense.b(j, view)) > 0)
            np.testing.assert_array_equal(np.sort(mine), want)
    rng = np.random.default_rng(fresh_seed)
    p = rng.random(a).astype(np.float32)
    p *= 0.9 / p.sum()
    for j, view in zip(rng.integers(0, dense.num_positions, 5), rng.integers(0, v, 5), strict=True):
        got = sparse.after_miss(jnp.asarray(p), jnp.float32(0.1), j, view)
        want = dense.after_miss(jnp.asarray(p), jnp.float32(0.1), j, view)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("kind", ["dense", "sparse"])
def test_scores_match_brute_force(coarse_room, coarse_config, params, kind, fresh_seed):
    tables = _tables(kind, coarse_room, coarse_config, params)
    rng = np.random.default_rng(fresh_seed)
    a = coarse_room.num_admissible
    p = rng.random(a).astype(np.float32)
    p /= p.sum()
    detect, cover, union = planner.score_all(tables, jnp.asarray(p))
    num_p, num_v = tables.num_positions, tables.num_views
    assert detect.shape == (num_p, num_v) and union.shape == (num_p,)
    ub = np.asarray(tables.union(), np.float64)
    for j in range(num_p):
        bj = np.asarray(tables.b_position(j), np.float64)
        np.testing.assert_allclose(np.asarray(detect[j]), bj @ p, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(np.asarray(cover[j]), (bj > 0) @ p, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(float(union[j]), p[(bj > 0).any(0)].sum(), rtol=1e-5)
        np.testing.assert_allclose(np.asarray(ub[j]), (bj > 0).any(0).astype(float))
        np.testing.assert_array_equal(
            np.asarray(tables.b(j, 3)), np.asarray(tables.b_position(j))[3]
        )
        one = planner.score_position(tables, jnp.int32(j), jnp.asarray(p))
        np.testing.assert_allclose(np.asarray(one.detect), np.asarray(detect[j]), rtol=1e-6)


@pytest.mark.parametrize("kind", ["dense", "sparse"])
def test_grouped_scoring_matches_per_episode_products(
    coarse_room, coarse_config, params, kind, fresh_seed
):
    """Tiles of episodes sharing a position give each episode its own position's scores."""
    tables = _tables(kind, coarse_room, coarse_config, params)
    rng = np.random.default_rng(fresh_seed)
    num_e, a = 37, coarse_room.num_admissible
    p = rng.random((num_e, a)).astype(np.float32)
    pos = rng.integers(0, tables.num_positions, num_e).astype(np.int32)
    pos[:12] = 1  # one crowded position (spans several tiles)
    active = rng.random(num_e) < 0.8
    for tile in (1, 4, 16):
        s = planner.score_episodes(
            tables, jnp.asarray(pos), jnp.asarray(p), jnp.asarray(active), opts(tile)
        )
        for e in range(num_e):
            want = planner.score_position(tables, jnp.int32(pos[e]), jnp.asarray(p[e]))
            for got, ref in zip(s, want, strict=True):
                if active[e]:
                    np.testing.assert_allclose(
                        np.asarray(got[e]), np.asarray(ref), rtol=1e-5, atol=1e-7
                    )
                else:
                    assert not np.asarray(got[e]).any()


@pytest.mark.skipif(jax.default_backend() == "gpu", reason="checks the refusal off a GPU")
def test_split_score_precision_is_refused_off_a_gpu(coarse_room, coarse_config, params):
    options = ExecOptions(score_precision="bf16x3")
    with pytest.raises(ConfigError, match=r"ExecOptions\.score_precision = 'bf16x3' needs a GPU"):
        sim.run_episodes(jax.random.key(0), coarse_room, coarse_config, params, 2, 0, options)


@pytest.mark.skipif(jax.default_backend() != "gpu", reason="the tensor-core splits need a GPU")
@pytest.mark.parametrize("precision, rtol", [("bf16x3", 5e-5)])
def test_split_score_precisions_match_float32_on_a_gpu(
    coarse_room, coarse_config, params, precision, rtol, fresh_seed
):
    tables = _tables("dense", coarse_room, coarse_config, params)
    rng = np.random.default_rng(fresh_seed)
    num_e, a = 64, coarse_room.num_admissible
    p = jnp.asarray(rng.dirichlet(np.ones(a), num_e).astype(np.float32))
    pos = jnp.asarray(rng.integers(0, tables.num_positions, num_e).astype(np.int32))
    on = jnp.ones(num_e, bool)
    want = planner.score_episodes(tables, pos, p, on, opts(16))
    got = planner.score_episodes(tables, pos, p, on, opts(16, precision))
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=rtol, atol=1e-9)


@pytest.mark.skipif(jax.default_backend() != "gpu", reason="the compiled kernel needs a GPU")
@pytest.mark.parametrize("precision, rtol", [("highest", 1e-5), ("bf16x3", 5e-5)])
def test_compiled_kernel_matches_xla_on_a_gpu(
    coarse_room, coarse_config, params, precision, rtol, fresh_seed
):
    tables = planner.build_view_tables(coarse_room, coarse_config, params.model, params.view)
    rng = np.random.default_rng(fresh_seed)
    num_e, a = 64, coarse_room.num_admissible
    p = jnp.asarray(rng.dirichlet(np.ones(a), num_e).astype(np.float32))
    pos = jnp.asarray(rng.integers(0, tables.num_positions, num_e).astype(np.int32))
    on = jnp.asarray(rng.random(num_e) < 0.9)
    want = planner.score_episodes(tables, pos, p, on, opts(16))
    width = sim.loop_width(a, opts(16, kernel="pallas"))
    wide = planner.pad_voxels(tables, width)
    got = planner.score_episodes(wide, pos, sim.widen(p, width), on, opts(16, precision, "pallas"))
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=rtol, atol=1e-8)


@pytest.mark.skipif(jax.default_backend() != "gpu", reason="the compiled kernel needs a GPU")
@pytest.mark.parametrize("splits", [1, 4])
def test_compiled_kernel_applies_misses_as_xla_on_a_gpu(
    coarse_room, coarse_config, params, splits, fresh_seed
):
    """The compiled kernel's eq. (2) update (and products after it) against XLA's update of the
    same beliefs, in float32; episodes without a miss keep their beliefs bit for bit."""
    tables = planner.build_view_tables(coarse_room, coarse_config, params.model, params.view)
    rng = np.random.default_rng(fresh_seed)
    num_e, a = 64, coarse_room.num_admissible
    width = sim.loop_width(a, opts(16, kernel="pallas"))
    wide = planner.pad_voxels(tables, width)
    p = jnp.asarray(sim.widen(rng.dirichlet(np.ones(a), num_e).astype(np.float32), width))
    pos = jnp.asarray(rng.integers(0, tables.num_positions, num_e).astype(np.int32))
    view = rng.integers(0, tables.num_views, num_e).astype(np.int32)
    view = jnp.asarray(np.where(rng.random(num_e) < 0.6, view, -1).astype(np.int32))
    norm = jnp.asarray(rng.uniform(0.5, 1.0, num_e).astype(np.float32))
    on = jnp.ones(num_e, bool)
    updated = jax.vmap(
        lambda q, j, v, n: jnp.where(
            v >= 0, wide.after_miss(q, 0.05, j, jnp.maximum(v, 0), n)[0], q
        )
    )(p, pos, view, norm)
    want = planner.score_episodes(wide, pos, updated, on, opts(16))
    rows, tpos = planner.tile_layout(pos, on, tables.num_positions, 16)
    out, got_p = tile_kernel.gathered_tile_products(
        p, wide.blocks, rows, tpos, (view, norm), voxel_splits=splits
    )
    np.testing.assert_allclose(np.asarray(got_p), np.asarray(updated), rtol=1e-6, atol=0)
    kept = np.asarray(view) < 0
    np.testing.assert_array_equal(np.asarray(got_p)[kept], np.asarray(p)[kept])
    got = np.asarray(planner.untile(out, rows, num_e))
    assert np.isfinite(got).all()
    np.testing.assert_allclose(
        got[:, : tables.num_views], np.asarray(want.detect), rtol=1e-5, atol=1e-8
    )


def test_view_tables_match_reference(coarse_room, coarse_config, params):
    tables = planner.build_view_tables(coarse_room, coarse_config, params.model, params.view)
    ref = reference.ReferenceSearch(coarse_room, coarse_config, params)
    vis = np.asarray(coarse_room.visible)
    assert (vis != np.stack(ref.visible)).mean() < 1e-3
    for j in range(tables.num_positions):
        got = np.asarray(tables.b_position(j))
        want = ref.b[j]
        assert ((got > 0) != (want > 0)).mean() < 1e-3
        both = (got > 0) & (want > 0)
        np.testing.assert_allclose(got[both], want[both], rtol=1e-4)


def test_move_rule_and_scores():
    p = Params()
    cover = jnp.array([0.01, 0.049, 0.02])
    assert bool(planner.must_move(cover, p))
    assert not bool(planner.must_move(cover.at[1].set(0.05), p))
    union = jnp.array([0.5, 0.3, 0.2, 0.4])
    travel = jnp.array([0.0, 1.0, jnp.inf, 30.0])
    s = np.asarray(planner.move_scores(union, travel, jnp.int32(0), p))
    assert s[0] == -np.inf and s[2] == -np.inf and np.argmax(s) == 3
    s = np.asarray(planner.move_scores(union, travel, jnp.int32(0), p.replace(move_by_cost=True)))
    # by cost: 0.3 / (1/0.35 + 64) beats 0.4 / (30/0.35 + 64)
    assert np.argmax(s) == 1
    np.testing.assert_allclose(s[1], 0.3 / (1 / 0.35 + 64.0), rtol=1e-6)


def test_the_auto_score_tile_follows_the_batch_the_positions_and_the_backend():
    auto = ExecOptions()
    assert auto.score_tile == "auto"
    if jax.default_backend() == "cpu":
        assert planner.score_tile(auto, 64, 14) == 8  # fewer than 16 episodes per position
        assert planner.score_tile(auto, 1024, 14) == 32
    else:
        assert planner.score_tile(auto, 1024, 14) == 128
    assert planner.score_tile(auto, 4, 14) == 4  # never more than the batch
    kernel = ExecOptions(score_kernel="pallas_interpret")
    assert planner.score_tile(kernel, 1024, 14) == 128  # the kernel's measured setting
    assert planner.score_tile(ExecOptions(score_tile=100), 1024, 14) == 100
    assert planner.score_tile(ExecOptions(score_tile=100), 50, 14) == 50
    for bad in ("big", 0, 5000, 2.5):
        with pytest.raises(ConfigError, match="ExecOptions.score_tile"):
            ExecOptions(score_tile=bad)
