"""The Pallas tile kernel (jaxsearch.tile_kernel), run in Pallas's interpreter on the CPU,
against NumPy's products and against planner.score_episodes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsearch import planner, sim
from jaxsearch.config import AttentionParams, ConfigError, ExecOptions
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY
from jaxsearch.tile_kernel import (
    LANES,
    VOXEL_MULTIPLE,
    gathered_tile_products,
    kernel_tile,
    row_pieces,
)


@given(st.integers(1, 300))
def test_row_pieces_cover_the_rows_in_powers_of_two(num_rows):
    pieces = row_pieces(num_rows)
    starts = [0] + [first + size for first, size in pieces][:-1]
    assert [first for first, _ in pieces] == starts  # consecutive from row 0
    sizes = [size for _, size in pieces]
    assert all(s >= 16 and s & (s - 1) == 0 for s in sizes)
    covered = sum(sizes)
    assert num_rows <= covered < num_rows + 16 or covered == 16  # padding under one piece


@pytest.mark.parametrize("num_r", [5, 17, 74])  # one piece; 16 + 16; 64 + 16 (the office)
@settings(max_examples=3)
@given(
    num_e=st.integers(1, 40),
    num_a=st.integers(1, 200),
    num_p=st.integers(1, 4),
    seed=st.integers(0, 2**31 - 1),
    precision=st.sampled_from(["highest", "bf16x3"]),
    splits=st.integers(1, 4),
)
def test_kernel_equals_numpy_products(num_e, num_a, num_r, num_p, seed, precision, splits):
    rng = np.random.default_rng(seed)
    tile, num_tiles = 8, 3
    p = rng.random((num_e, num_a), np.float32)
    blocks = rng.random((num_p, num_r, num_a), np.float32)
    rows = rng.integers(0, num_e + 2, (num_tiles, tile)).astype(np.int32)  # >= E: unused lanes
    position = rng.integers(-1, num_p, num_tiles).astype(np.int32)  # -1: an empty tile
    out = np.asarray(
        gathered_tile_products(
            p, blocks, rows, position, rows_per_program=4, chunk=32, voxel_splits=splits,
            precision=precision, interpret=True,
        )
    )  # fmt: skip
    assert out.shape == (num_tiles, tile, num_r)
    for t in range(num_tiles):
        if position[t] < 0:
            assert not out[t].any()
            continue
        used = rows[t] < num_e
        want = p[rows[t][used]].astype(np.float64) @ blocks[position[t]].T.astype(np.float64)
        tol = (2e-6 if precision == "highest" else 2e-5) * num_a
        np.testing.assert_allclose(out[t][used], want, rtol=0, atol=tol)
        assert not out[t][~used].any()  # unused lanes are zero


@settings(max_examples=6)
@given(
    num_e=st.integers(1, 30),
    num_a=st.integers(1, 150),
    seed=st.integers(0, 2**31 - 1),
    splits=st.integers(1, 3),
)
def test_kernel_applies_the_misses_before_its_products(num_e, num_a, seed, splits):
    """With ``miss``, each tiled belief whose view is >= 0 takes eq. (2) for that block row at its
    tile's position (NumPy's p (1 - b) / norm), the products are of the updated beliefs, and
    beliefs in no tile (or in an empty tile) are returned unchanged."""
    rng = np.random.default_rng(seed)
    num_r, num_p, tile, num_tiles = 17, 3, 8, 4
    p = rng.random((num_e, num_a), np.float32)
    blocks = rng.random((num_p, num_r, num_a), np.float32)
    lanes = np.full(num_tiles * tile, num_e + 1, np.int32)  # each episode in at most one lane
    slots = rng.choice(num_tiles * tile, num_e, replace=False)
    tiled = rng.random(num_e) < 0.8
    lanes[slots[tiled]] = np.flatnonzero(tiled)
    rows = lanes.reshape(num_tiles, tile)
    position = rng.integers(-1, num_p, num_tiles).astype(np.int32)
    view = np.where(rng.random(num_e) < 0.6, rng.integers(0, num_r, num_e), -1).astype(np.int32)
    norm = rng.uniform(0.2, 1.0, num_e).astype(np.float32)
    out, got_p = gathered_tile_products(
        p, blocks, rows, position, (view, norm), rows_per_program=4, chunk=32,
        voxel_splits=splits, interpret=True,
    )  # fmt: skip
    want_p = p.copy()
    for t in range(num_tiles):
        for e in rows[t][rows[t] < num_e]:
            if position[t] >= 0 and view[e] >= 0:
                want_p[e] = p[e] * (1 - blocks[position[t], view[e]]) / norm[e]
    np.testing.assert_allclose(np.asarray(got_p), want_p, rtol=1e-6, atol=0)
    for t in range(num_tiles):
        used = rows[t] < num_e
        if position[t] < 0:
            continue
        want = want_p[rows[t][used]].astype(np.float64) @ blocks[position[t]].T.astype(np.float64)
        np.testing.assert_allclose(np.asarray(out)[t][used], want, rtol=0, atol=2e-6 * num_a)


@settings(max_examples=6)
@given(num_e=st.integers(1, 40), seed=st.integers(0, 2**31 - 1))
def test_kernel_on_the_loops_tile_layout_with_empty_lane_groups(num_e, seed):
    """planner.tile_layout fills each position's tiles lane by lane, so a position with few
    episodes leaves whole lane groups empty, which the kernel skips: its updated beliefs and
    products are still NumPy's for every active episode, and inactive ones keep their beliefs."""
    rng = np.random.default_rng(seed)
    num_a, num_r, num_p, tile = 70, 17, 5, 16
    p = rng.random((num_e, num_a), np.float32)
    blocks = rng.random((num_p, num_r, num_a), np.float32)
    position = rng.integers(0, num_p, num_e).astype(np.int32)
    active = rng.random(num_e) < 0.9
    rows, tile_position = planner.tile_layout(
        jnp.asarray(position), jnp.asarray(active), num_p, tile
    )
    view = np.where(rng.random(num_e) < 0.6, rng.integers(0, num_r, num_e), -1).astype(np.int32)
    norm = rng.uniform(0.2, 1.0, num_e).astype(np.float32)
    out, got_p = gathered_tile_products(
        p, blocks, rows, tile_position, (view, norm), rows_per_program=4, chunk=32,
        interpret=True,
    )  # fmt: skip
    want_p = p.copy()
    hit = active & (view >= 0)
    b = blocks[position[hit], view[hit]]
    want_p[hit] = p[hit] * (1 - b) / norm[hit, None]
    np.testing.assert_allclose(np.asarray(got_p), want_p, rtol=1e-6, atol=0)
    scores = np.asarray(planner.untile(out, rows, num_e))
    want = np.einsum("ea,era->er", want_p.astype(np.float64), blocks[position].astype(np.float64))
    np.testing.assert_allclose(scores[active], want[active], rtol=0, atol=2e-6 * num_a)
    assert not scores[~active].any()


def test_kernel_gives_score_episodes_scores(coarse_room, coarse_config, params, fresh_seed):
    tables = sim.view_tables(coarse_room, coarse_config, params, ExecOptions(view_layout="dense"))
    e, tile = 12, 4
    key = jax.random.split(jax.random.key(fresh_seed), 3)
    p = jax.random.uniform(key[0], (e, coarse_room.num_admissible))
    position = jax.random.randint(key[1], (e,), 0, tables.num_positions)
    active = jax.random.bernoulli(key[2], 0.8, (e,))
    want = planner.score_episodes(tables, position, p, active, ExecOptions(score_tile=tile))
    kernel = ExecOptions(score_tile=tile, score_kernel="pallas_interpret")
    got = planner.score_episodes(tables, position, p, active, kernel)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-6)
    assert not np.asarray(got.mass)[~np.asarray(active)].any()  # finished episodes: no scores


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"score_kernel": "cuda"}, r"ExecOptions\.score_kernel = 'cuda'; allowed 'xla'"),
        ({"score_kernel": "pallas", "view_layout": "sparse"}, r"needs dense tables"),
        ({"kernel_voxel_splits": 0}, r"ExecOptions\.kernel_voxel_splits = 0 is out of range"),
    ],
)
def test_score_kernel_settings_are_checked(fields, match):
    with pytest.raises(ConfigError, match=match):
        ExecOptions(**fields)


@pytest.mark.skipif(jax.default_backend() == "gpu", reason="checks the refusal off a GPU")
def test_compiled_kernel_is_refused_off_a_gpu(coarse_room, coarse_config, params):
    options = ExecOptions(score_kernel="pallas")
    with pytest.raises(ConfigError, match=r"ExecOptions\.score_kernel = 'pallas' needs a GPU"):
        sim.run_episodes(jax.random.key(0), coarse_room, coarse_config, params, 2, 0, options)


def test_loop_width_pads_to_aligned_rows():
    assert sim.loop_width(3092, ExecOptions()) == 3092  # XLA: unpadded
    kernel = KERNEL
    for a in (1, 63, 64, 65, 3092, 44377):
        w = sim.loop_width(a, kernel)
        assert w % VOXEL_MULTIPLE == 0 and a <= w < a + VOXEL_MULTIPLE


KERNEL = ExecOptions(score_kernel="pallas_interpret", score_tile=8)


def test_episodes_with_the_kernel_equal_xla_episodes(
    coarse_room, coarse_config, params, fresh_seed
):
    """The interpreted kernel in the whole loop (padded beliefs and tables) takes the same
    decisions as XLA's scoring, episode by episode."""
    key = jax.random.key(fresh_seed)
    want = sim.run_episodes(key, coarse_room, coarse_config, params, 16)
    got = sim.run_episodes(key, coarse_room, coarse_config, params, 16, options=KERNEL)
    for field in ("found", "actions", "moves", "view_log", "position_log"):
        np.testing.assert_array_equal(
            np.asarray(getattr(got, field)), np.asarray(getattr(want, field))
        )
    np.testing.assert_allclose(np.asarray(got.final_p_out), np.asarray(want.final_p_out), rtol=1e-4)


def test_run_batch_with_the_kernel_returns_unpadded_beliefs(
    coarse_room, coarse_config, params, fresh_seed
):
    prm = canonical_params(params)
    draws = sim.draw_episodes(jax.random.key(5), coarse_room, coarse_config, prm, 6)
    a = coarse_room.num_admissible
    rng = np.random.default_rng(fresh_seed)
    p = rng.dirichlet(np.ones(a), 6).astype(np.float32) * 0.9
    prior = (jnp.asarray(p), jnp.full((6,), 0.1, jnp.float32))
    finals = []
    for options in (ExecOptions(view_layout="dense"), KERNEL):
        tables = sim.view_tables(coarse_room, coarse_config, prm, options)
        assert tables.blocks.shape[-1] == a  # the padding lives inside the loop only
        final = sim.run_batch(
            draws, coarse_room, tables, coarse_config, prm, options, GREEDY, prior
        )
        finals.append(final)
    want, got = finals
    assert got.p.shape == want.p.shape == (6, a)
    np.testing.assert_array_equal(np.asarray(got.actions), np.asarray(want.actions))
    np.testing.assert_allclose(np.asarray(got.p), np.asarray(want.p), rtol=1e-4, atol=1e-9)


def test_a_padded_step_takes_an_unpadded_saliency(coarse_room, coarse_config, params, fresh_seed):
    """Rendered looks give a saliency over the A voxels; the loop's padded beliefs (and the
    padded saliency evidence of the bounded rule) take it."""
    config = coarse_config
    prm = canonical_params(params.replace(attention=AttentionParams(enabled=True)))
    draws = sim.draw_episodes(jax.random.key(2), coarse_room, config, prm, 1)
    d = jax.tree.map(lambda x: x[0], draws)
    state = sim.reset_from_draws(d, coarse_room, config, prm, saliency_memory=True)
    tables = sim.view_tables(coarse_room, config, prm, KERNEL)
    saliency = jnp.asarray(
        np.random.default_rng(fresh_seed).random(coarse_room.num_admissible), jnp.float32
    )
    obs = sim.Observation(found=jnp.bool_(False), saliency=saliency)

    def applied(s, tabs):
        scores = planner.score_position(tabs, s.position, s.p)
        action = GREEDY.decide(s, scores, coarse_room, config, prm)
        return sim.apply(s, action, obs, coarse_room, tabs, config, prm)

    plain = applied(state, tables)
    wide_tables, wide = sim.loop_inputs(tables, state, KERNEL)
    padded = applied(wide, wide_tables)
    a = coarse_room.num_admissible
    assert padded.p.shape[-1] > a and not np.asarray(padded.p[a:]).any()
    np.testing.assert_allclose(np.asarray(padded.p[:a]), np.asarray(plain.p), rtol=1e-5, atol=1e-9)
    assert padded.seen.shape == padded.p.shape and not np.asarray(padded.seen[a:]).any()
    np.testing.assert_array_equal(np.asarray(padded.seen[:a]), np.asarray(plain.seen))


@given(st.integers(1, 4096))
def test_kernel_tiles_are_powers_of_two_of_at_least_16(tile):
    k = kernel_tile(tile)
    assert k >= max(tile, 16) and k & (k - 1) == 0 and (k == 16 or k < 2 * tile)
    assert k % min(LANES, k) == 0  # the programs of a tile divide it


def test_a_deferred_miss_equals_the_update_at_once(coarse_room, coarse_config, params, fresh_seed):
    """A loop with the kernel defers each miss's update to the next scoring pass: the step then
    leaves p as it is and records the miss; applying it (in the kernel, or in XLA at a loop's
    end) gives the belief, p_out and next scores of the update at once."""
    config = coarse_config
    assert sim.defers_update(KERNEL) and not sim.defers_update(ExecOptions())
    assert not sim.defers_update(KERNEL, observe=lambda *a: True)  # rendered: at once
    prm = canonical_params(params)
    e = 16
    draws = sim.draw_episodes(jax.random.key(3), coarse_room, config, prm, e)
    tables, state = sim.loop_inputs(
        sim.view_tables(coarse_room, config, prm, KERNEL),
        jax.vmap(lambda d: sim.reset_from_draws(d, coarse_room, config, prm))(draws),
        KERNEL,
    )
    rng = np.random.default_rng(fresh_seed)
    p = np.zeros(state.p.shape, np.float32)
    p[:, : coarse_room.num_admissible] = rng.dirichlet(np.ones(coarse_room.num_admissible), e)
    pos = rng.integers(0, tables.num_positions, e).astype(np.int32)
    state = sim.EpisodeState(
        **{**vars(state), "p": jnp.asarray(0.9 * p), "position": jnp.asarray(pos)}
    )
    scores = sim.score_states(tables, state, KERNEL)
    action = jax.vmap(lambda s, sc: GREEDY.decide(s, sc, coarse_room, config, prm))(state, scores)
    norm = sim.miss_normalizers(tables, state, scores, action.view)
    found = jnp.arange(e) % 4 == 0  # the others miss unless they move

    def stepped(defer):
        return jax.vmap(
            lambda s, a, f, n: sim.apply(
                s, a, sim.Observation(f), coarse_room, tables, config, prm, n, defer
            )
        )(state, action, found, norm)

    now, later = stepped(False), stepped(True)
    looked = np.asarray(now.actions > state.actions)
    missed = looked & ~np.asarray(found)
    assert missed.any()
    np.testing.assert_array_equal(np.asarray(later.p), np.asarray(state.p))  # untouched
    np.testing.assert_array_equal(np.asarray(later.pending_view >= 0), missed)
    np.testing.assert_allclose(np.asarray(later.p_out), np.asarray(now.p_out), rtol=1e-6)
    applied = sim.apply_pending(tables, later)
    np.testing.assert_allclose(np.asarray(applied.p), np.asarray(now.p), rtol=1e-6, atol=1e-12)
    got_scores, fused = sim.score_states_after_misses(tables, later, KERNEL)
    np.testing.assert_allclose(np.asarray(fused.p), np.asarray(now.p), rtol=1e-6, atol=1e-12)
    assert not np.asarray(fused.pending_view >= 0).any()
    want_scores = sim.score_states(tables, now, KERNEL)
    for g, w in zip(got_scores, want_scores, strict=True):
        live = ~np.asarray(now.done)
        np.testing.assert_allclose(np.asarray(g)[live], np.asarray(w)[live], rtol=1e-5, atol=1e-7)
