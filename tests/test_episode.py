import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsearch import planner, sim
from jaxsearch.config import (
    AttentionParams,
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
    num_views,
    view_angles,
)
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY
from jaxsearch.reference import ReferenceSearch
from jaxsearch.scene_world import load_world


def as_np(res):
    return {k: np.asarray(v) for k, v in vars(res).items()}


@pytest.mark.parametrize("seed", [13, pytest.param(15851, marks=pytest.mark.slow)])
def test_jax_and_reference_take_identical_actions(room, default_config, params, seed):
    """200 seeded episodes per seed at 50 mm voxels: same views, positions and outcomes.

    The seeds are fixed: float32 (JAX) and float64 (reference) can disagree when a target voxel
    centre lies within ~1e-9 m of a frustum edge, which a search over 2400 random episodes hit
    once (seed 7932, episode 108: horizontal margin -2.7e-10 m).  Any other seed gives identical
    runs with probability close to, but not exactly, one.
    """
    n = 200
    key = jax.random.PRNGKey(seed)
    res = as_np(sim.run_episodes(key, room, default_config, params, n))
    ref = ReferenceSearch(room, default_config, params)
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, room, default_config, params, n))
    moved = 0
    for i in range(n):
        out = ref.replay(draws, i)
        k = res["actions"][i]
        assert out.views == res["view_log"][i][:k].tolist(), f"episode {i}"
        assert out.positions == res["position_log"][i][:k].tolist(), f"episode {i}"
        assert out.found == res["found"][i] and out.moves == res["moves"][i]
        assert math.isclose(out.time_s, res["time_s"][i], rel_tol=1e-4)
        assert math.isclose(out.distance_m, res["distance_m"][i], rel_tol=1e-4, abs_tol=1e-4)
        assert math.isclose(out.final_p_out, res["final_p_out"][i], rel_tol=1e-3)
        findable = ref.findable(draws.target_index[i], float(draws.target_yaw[i]))
        assert findable == bool(res["findable"][i])
        moved += out.moves > 0
    assert 0 < moved < n  # both NM and M episodes were compared
    assert (res["view_log"][:, 0] >= 0).all()


def test_same_seed_same_results_bit_for_bit(coarse_room, coarse_config, params):
    a = as_np(sim.run_episodes(jax.random.PRNGKey(7), coarse_room, coarse_config, params, 64))
    b = as_np(sim.run_episodes(jax.random.PRNGKey(7), coarse_room, coarse_config, params, 64))
    c = as_np(sim.run_episodes(jax.random.PRNGKey(8), coarse_room, coarse_config, params, 64))
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k
    assert a["target_index"].tobytes() != c["target_index"].tobytes()


def test_chunked_run_equals_one_call(coarse_room, coarse_config, params):
    key = jax.random.PRNGKey(3)
    whole = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 32))
    first = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 16, first_episode=0))
    second = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 16, first_episode=16))
    for k in whole:
        assert whole[k].tobytes() == np.concatenate([first[k], second[k]]).tobytes(), k
    # the chunk size used inside the call does not change results either
    small = as_np(
        sim.run_episodes(key, coarse_room, coarse_config, params, 32, options=ExecOptions(slots=5))
    )
    for k in whole:
        assert whole[k].tobytes() == small[k].tobytes(), k


@settings(max_examples=12)  # each shape compiles anew
@given(
    rows=st.integers(1, 40),
    rows_at_once=st.integers(0, 50),  # 0: the select
    seed=st.integers(0, 2**31 - 1),
)
def test_refill_rows_writes_the_row_into_exactly_the_refilled_rows(rows, rows_at_once, seed):
    rng = np.random.default_rng(seed)
    p = rng.random((rows, 7)).astype(np.float32)
    refill = rng.random(rows) < rng.random()
    row = rng.random(7).astype(np.float32)
    got = np.asarray(sim.refill_rows(jnp.asarray(p), jnp.asarray(refill), row, rows_at_once))
    want = np.where(refill[:, None], row[None], p)
    assert got.tobytes() == want.tobytes()


def test_streamed_run_is_the_same_when_refills_take_several_scatters(
    coarse_room, coarse_config, params, fresh_seed
):
    """With one row per scatter (many scatters per refill) and the collection in every
    iteration (no cond), a streamed run equals the default (on the CPU, the select over every
    row, under a cond)."""
    key = jax.random.PRNGKey(fresh_seed)
    options = ExecOptions(slots=8)
    whole = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 40, 0, options))
    scatters = options.replace(refill_rows=1, collect_when_ended=False)
    one_row = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 40, 0, scatters))
    for k in whole:
        assert whole[k].tobytes() == one_row[k].tobytes(), k


def test_sparse_and_dense_view_layouts_take_the_same_decisions(
    coarse_room, coarse_config, params, fresh_seed
):
    key = jax.random.PRNGKey(fresh_seed)
    cfg = coarse_config
    sparse_opt, dense_opt = ExecOptions(view_layout="sparse"), ExecOptions(view_layout="dense")
    sparse = as_np(sim.run_episodes(key, coarse_room, cfg, params, 48, options=sparse_opt))
    dense = as_np(sim.run_episodes(key, coarse_room, cfg, params, 48, options=dense_opt))
    assert isinstance(sim.view_tables(coarse_room, cfg, params, dense_opt), planner.ViewTables)
    tables = sim.view_tables(coarse_room, cfg, params, sparse_opt)
    assert isinstance(tables, planner.SparseViewTables)
    # "auto" picks dense while the blocks fit the limit, sparse beyond it
    need = sim.view_tables(coarse_room, cfg, params, dense_opt).blocks.nbytes
    assert sim.table_layout(coarse_room, cfg, ExecOptions()) == "dense"
    small = ExecOptions(dense_tables_max_bytes=need - 1)
    assert sim.table_layout(coarse_room, cfg, small) == "sparse"
    assert sim.table_layout(coarse_room, cfg, small.replace(dense_tables_max_bytes=need)) == "dense"
    for k in ("found", "actions", "moves", "view_log", "position_log", "target_index"):
        np.testing.assert_array_equal(sparse[k], dense[k], err_msg=k)
    for k in ("time_s", "distance_m"):
        np.testing.assert_allclose(sparse[k], dense[k], rtol=1e-5, err_msg=k)
    # p_out after tens of updates summed in two orders (gathers against products): a few ulps
    # per update accumulate (1.2e-5 seen once in 48 episodes)
    np.testing.assert_allclose(sparse["final_p_out"], dense["final_p_out"], rtol=1e-4)


def test_run_episodes_compiles_once(coarse_room, coarse_config):
    cfg = coarse_config.replace(max_actions=17)  # a config no other test uses
    sim.run_with_tables.clear_cache()
    sim.run_episodes(jax.random.PRNGKey(0), coarse_room, cfg, Params(), 8)
    sim.run_episodes(
        jax.random.PRNGKey(1),
        coarse_room,
        cfg,
        Params(theta_move=0.02, look_time_s=30.0, move_by_cost=True),
        8,
        8,
    )
    sim.run_episodes(jax.random.PRNGKey(2), coarse_room, cfg, Params(p_out=np.float64(0.1)), 8)
    assert sim.run_with_tables._cache_size() == 1
    # a new detection profile rebuilds the tables (traced values, same compilation)
    sim.run_episodes(
        jax.random.PRNGKey(3), coarse_room, cfg, Params(model=DetectionProfile(b_max=0.8)), 8
    )
    assert sim.run_with_tables._cache_size() == 1


def test_outputs_are_finite_and_consistent(coarse_room, coarse_config, params):
    r = as_np(sim.run_episodes(jax.random.PRNGKey(11), coarse_room, coarse_config, params, 128))
    for k in ("time_s", "distance_m", "final_p_out"):
        assert np.all(np.isfinite(r[k])), k
    assert np.all((r["actions"] >= 1) & (r["actions"] <= coarse_config.max_actions))
    assert np.all(r["found"] | (r["actions"] == coarse_config.max_actions))
    assert np.array_equal(r["moved"], r["moves"] > 0)
    assert np.all(r["distance_m"][~r["moved"]] == 0)
    # every look costs at least the look time
    assert np.all(r["time_s"] >= r["actions"] * params.look_time_s - 1e-3)
    assert 0.5 < r["found"].mean() <= 1.0 and r["findable"].all()
    # logs: one entry per action, -1 afterwards
    for i in range(128):
        k = r["actions"][i]
        assert (r["view_log"][i, :k] >= 0).all() and (r["view_log"][i, k:] == -1).all()


def test_success_rate_within_budget_is_reported_and_uniform_placement_is_harder(
    coarse_room, coarse_config
):
    key = jax.random.PRNGKey(5)
    f = as_np(sim.run_episodes(key, coarse_room, coarse_config, Params(), 128))
    u = as_np(
        sim.run_episodes(
            key, coarse_room, coarse_config.replace(placement="uniform"), Params(), 128
        )
    )
    assert f["findable"].all() and not u["findable"].all()
    assert f["found"].mean() > u["found"].mean()
    assert not (u["found"] & ~u["findable"]).any()  # an undetectable target is never found


def test_parameter_sweep_by_vmap(coarse_room, coarse_config):
    """Params are a pytree: a sweep over theta_move is one vmapped call of the episode core."""
    thetas = jnp.array([0.0, 0.05, 0.5])
    base = canonical_params(Params())
    sweep = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), base).replace(
        theta_move=thetas
    )
    key = jax.random.PRNGKey(2)
    eps = jnp.arange(16, dtype=jnp.int32)
    out = jax.vmap(lambda p: sim.run_traced(key, coarse_room, p, eps, coarse_config))(sweep)
    moves = np.asarray(out.moves)
    assert moves.shape == (3, 16)
    assert moves[0].sum() == 0  # theta 0 never moves
    assert moves[2].mean() > moves[1].mean()
    single = as_np(sim.run_episodes(key, coarse_room, coarse_config, Params(theta_move=0.5), 16))
    assert np.array_equal(single["moves"], moves[2])


def test_target_in_plain_view_is_found_by_the_first_look(room, default_config, params, fresh_seed):
    """Prior concentrated around the target (a 0.3 m box), target in range, unoccluded and facing
    the camera: the first look must find it in >= 90% of such episodes."""
    cfg = default_config
    tables = planner.build_view_tables(room, cfg, params.model, params.view)
    centers = np.asarray(room.admissible_centers)
    cams = np.asarray(planner.camera_positions(room, params.view))
    rng = np.random.default_rng(fresh_seed)
    draws, priors = [], []
    while len(draws) < 1000:
        j = int(rng.integers(room.num_positions))
        a = int(rng.integers(room.num_admissible))
        b = np.asarray(tables.b_position(j))[:, a]
        if b.max() < 0.9:  # in range, in view, unoccluded, near the axis of some view
            continue
        to_cam = cams[j, :2] - centers[a, :2]
        yaw = math.atan2(to_cam[1], to_cam[0]) + rng.uniform(-0.3, 0.3)  # facing the camera
        box = np.all(np.abs(centers - centers[a]) <= 0.15, axis=1)
        p = np.where(box, 1.0, 0.0)
        p = p / p.sum() * (1 - params.p_out)
        priors.append(p.astype(np.float32))
        draws.append((j, a, yaw, rng.random(cfg.max_actions)))
    d = sim.Draws(
        start_position=jnp.array([x[0] for x in draws], jnp.int32),
        target_index=jnp.array([x[1] for x in draws], jnp.int32),
        target_yaw=jnp.array([x[2] for x in draws], jnp.float32),
        findable=jnp.ones(len(draws), bool),
        detect_u=jnp.array(np.stack([x[3] for x in draws]), jnp.float32),
    )
    prior_p = jnp.asarray(np.stack(priors))
    prior_out = jnp.full(len(draws), params.p_out, jnp.float32)
    run = jax.jit(
        lambda dr, pp, po: sim.run_batch(
            dr, room, tables, cfg, params, sim.DEFAULT_OPTIONS, GREEDY, (pp, po)
        )
    )
    final = run(d, prior_p, prior_out)
    first_look = np.asarray(final.found) & (np.asarray(final.actions) == 1)
    print(f"found by the first look: {first_look.mean():.3f}")
    assert first_look.mean() >= 0.9, first_look.mean()


def test_bad_inputs_get_clear_errors(coarse_room, coarse_config, params):
    with pytest.raises(ConfigError, match=r"built with StaticConfig\.voxel_size_m = 0\.1"):
        sim.run_episodes(jax.random.PRNGKey(0), coarse_room, StaticConfig(), params, 4)
    with pytest.raises(ConfigError, match="num_episodes"):
        sim.run_episodes(jax.random.PRNGKey(0), coarse_room, coarse_config, params, 0)
    with pytest.raises(ConfigError, match="first_episode"):
        sim.run_episodes(
            jax.random.PRNGKey(0), coarse_room, coarse_config, params, 4, first_episode=-1
        )
    with pytest.raises(ConfigError, match="params must be a Params"):
        sim.run_episodes(jax.random.PRNGKey(0), coarse_room, coarse_config, {"theta_move": 0.1}, 4)


def test_default_office_runs_a_batch(default_config, params):
    w = load_world("office", default_config)
    r = as_np(sim.run_episodes(jax.random.PRNGKey(0), w, default_config, params, 16))
    assert r["found"].shape == (16,) and np.all(np.isfinite(r["time_s"]))


def test_single_episode_api_matches_the_batch(coarse_room, coarse_config, params):
    key = jax.random.PRNGKey(21)
    batch = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 6))
    tables = planner.build_view_tables(coarse_room, coarse_config, params.model, params.view)
    for i in (0, 5):
        draws = sim.draw_episode(sim.episode_key(key, i), coarse_room, coarse_config, params)
        state = sim.reset_from_draws(draws, coarse_room, coarse_config, params)
        assert float(state.p.sum() + state.p_out) == pytest.approx(1.0, abs=1e-5)
        final = sim.run_episode(draws, coarse_room, tables, coarse_config, params)
        assert int(final.actions) == batch["actions"][i] and bool(final.found) == batch["found"][i]
        assert np.array_equal(np.asarray(final.view_log), batch["view_log"][i])


def test_slotted_observation_gives_identical_episodes(
    coarse_room, coarse_config, params, fresh_seed
):
    """run_batch with at most K observations per iteration (others wait), c at a time, equals
    the plain loop, with and without a saliency returned by the observation."""
    world, config = coarse_room, coarse_config
    key = jax.random.PRNGKey(fresh_seed)
    prm = canonical_params(params)
    tables = sim.view_tables(world, config, prm)
    ids = jnp.arange(12, dtype=jnp.int32)

    options = ExecOptions(slots=12)

    def observe(draws, look, prm):
        return sim.abstract_observation(world, config, prm, draws, look)

    def observe_salient(draws, look, prm):
        # a saliency that depends on the look: a band of voxels beyond the range, raised
        xy = world.positions[look.position]
        far = jnp.linalg.norm(world.admissible_centers[:, :2] - xy, axis=1)
        band = (far > 3.0) & (far < 3.0 + 0.5 * (1 + look.index % 3))
        return sim.Observation(observe(draws, look, prm).found, band.astype(jnp.float32))

    plain = sim.run_with_tables(key, world, tables, prm, ids, config, options)
    on = canonical_params(params.replace(attention=AttentionParams(enabled=True)))
    # each (slots, chunk) pair compiles its own loop: one slot, slots < episodes in chunks,
    # and with a saliency slots = episodes in chunks that do not divide them
    cases = (
        (observe, prm, plain, ((1, None), (5, 2))),
        (observe_salient, on, None, ((12, 5),)),
    )
    for hook, prm_k, ref, slots_chunks in cases:
        if ref is None:  # the lockstep loop (observe in every episode's step) is the reference
            ref = sim.run_with_tables(
                key, world, tables, prm_k, ids, config, options, GREEDY, observe=hook
            )
            assert not np.array_equal(ref.view_log, plain.view_log)  # saliency changed looks
        for k, c in slots_chunks:
            slotted_options = options.replace(frames_per_iteration=k, frames_per_batch=c)
            slotted = sim.run_with_tables(
                key, world, tables, prm_k, ids, config, slotted_options, GREEDY, observe=hook
            )
            for a, b in zip(jax.tree.leaves(ref), jax.tree.leaves(slotted), strict=True):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("layout", ["dense", "sparse"])
def test_miss_normalizers_match_direct_float64_sums(coarse_room, coarse_config, layout, fresh_seed):
    """Eq. (2)'s normalizer from the scores (p_out + sum p - P_Psi(f)) against the direct sum in
    float64; with p_out = 0 and beliefs on the voxels a view sees with b = 1, the normalizer is
    tiny against sum p and the batch falls back to the direct sums."""
    params = Params(model=DetectionProfile(b_max=1.0))
    config = coarse_config
    tables = sim.view_tables(coarse_room, config, params, ExecOptions(view_layout=layout))
    rng = np.random.default_rng(fresh_seed)
    num_e, a = 24, coarse_room.num_admissible
    every_b = np.asarray(jax.vmap(tables.b_position)(jnp.arange(tables.num_positions)))
    pos = rng.integers(0, tables.num_positions, num_e).astype(np.int32)
    view = rng.integers(0, tables.num_views, num_e).astype(np.int32)
    sharp = np.argwhere(every_b.max(axis=2) >= 0.999)  # (position, view) pairs that see b = 1
    half = num_e // 2
    pos[half:], view[half:] = sharp[rng.integers(0, len(sharp), num_e - half)].T
    b = every_b[pos, view].astype(np.float64)
    p = rng.dirichlet(np.ones(a), num_e) * 0.95
    p_out = np.full(num_e, 0.05)
    for e in range(half, num_e):  # the second half: all mass where b = 1, none outside
        p[e] = np.where(b[e] >= 0.999, rng.random(a), 0.0)
        p[e] /= p[e].sum()
        p_out[e] = 0.0
    draws = sim.draw_episodes(jax.random.key(0), coarse_room, config, params, num_e)
    state = jax.vmap(lambda d: sim.reset_from_draws(d, coarse_room, config, params))(draws)
    state = sim.EpisodeState(
        **{
            **vars(state),
            "p": jnp.asarray(p, jnp.float32),
            "p_out": jnp.asarray(p_out, jnp.float32),
            "position": jnp.asarray(pos),
        }
    )
    scores = planner.score_episodes(
        tables, state.position, state.p, ~state.done, ExecOptions(score_tile=8)
    )
    p32 = np.asarray(state.p, np.float64)  # the float32 beliefs the run holds
    want = np.asarray(state.p_out, np.float64) + np.sum(p32 * (1 - b), axis=1)
    got = np.asarray(sim.miss_normalizers(tables, state, scores, jnp.asarray(view)))
    sure = p_out > 0
    np.testing.assert_allclose(got[sure], want[sure], rtol=2e-6)
    # tiny normalizers (sum p (1 - b) with b near 1) come from the direct float32 sums
    tiny = ~sure & (want > 1e-7)  # (b = 1 exactly on all the mass: eq. 2 is 0 / 0)
    assert tiny.sum() >= num_e // 4
    np.testing.assert_allclose(got[tiny], want[tiny], rtol=1e-3, atol=1e-9)
    # and every run's normalizer is that of the update it feeds: p' sums to 1 with p_out'
    for e in range(num_e):
        if want[e] > 1e-6:
            p_new, po_new = tables.after_miss(state.p[e], state.p_out[e], pos[e], view[e], got[e])
            assert abs(float(jnp.sum(p_new)) + float(po_new) - 1.0) < 1e-4


def test_decide_and_apply_take_the_references_decision_and_update_on_random_states(
    room, default_config, params, fresh_seed
):
    """The greedy policy's decide and apply, on random beliefs, positions, pan/tilt and
    just-moved flags, against the NumPy reference's decision rules and eq. (2) in float64."""
    rng = np.random.default_rng(fresh_seed)
    cfg, prm = default_config, canonical_params(params)
    tables = sim.view_tables(room, cfg, prm)
    ref = ReferenceSearch(room, cfg, params)
    angles = np.asarray(view_angles(cfg, params))
    draws = sim.draw_episodes(jax.random.key(int(rng.integers(1 << 30))), room, cfg, prm, 40)
    state0 = jax.vmap(lambda d: sim.reset_from_draws(d, room, cfg, prm))(draws)
    num_a, num_p = room.num_admissible, room.num_positions
    # beliefs of every spread; every third one holds its mass out of sight of its position
    # (so that the robot must move)
    position = rng.integers(0, num_p, 40)
    conc = rng.choice([0.05, 1.0, 50.0], 40)
    p = np.stack([rng.dirichlet(np.full(num_a, c)) for c in conc])
    unseen = ~np.stack([ref.union[j] > 0 for j in range(num_p)])
    for e in range(0, 40, 3):
        p[e] = np.where(unseen[position[e]], p[e], 0.0)
        p[e] /= p[e].sum()
    p *= 1 - float(params.p_out)
    state = sim.EpisodeState(**{
        **vars(state0),
        "p": jnp.asarray(p, jnp.float32),
        "position": jnp.asarray(position, jnp.int32),
        "pan": jnp.asarray(angles[rng.integers(0, len(angles), 40), 0]),
        "tilt": jnp.asarray(angles[rng.integers(0, len(angles), 40), 1]),
        "just_moved": jnp.asarray(rng.random(40) < 0.3),
    })  # fmt: skip
    scores = jax.vmap(lambda s: planner.score_position(tables, s.position, s.p))(state)
    action = jax.vmap(lambda s, sc: GREEDY.decide(s, sc, room, cfg, prm))(state, scores)
    miss = sim.Observation(found=jnp.zeros(40, bool))
    after = jax.vmap(lambda s, a, o: sim.apply(s, a, o, room, tables, cfg, prm))(
        state, action, miss
    )
    moves = 0
    for e in range(40):
        pe, pos = np.asarray(state.p[e], np.float64), int(state.position[e])
        move = not bool(state.just_moved[e]) and ref.must_move(pe, pos)
        assert bool(action.move[e]) == move, e
        if move:
            moves += 1
            new = ref.where_to_move(pe, pos)
            assert int(action.position[e]) == new and int(after.position[e]) == new
            assert float(after.distance_m[e]) == pytest.approx(ref.travel[pos, new], rel=1e-5)
            np.testing.assert_array_equal(np.asarray(after.p[e]), np.asarray(state.p[e]))
            continue
        pan, tilt = float(state.pan[e]), float(state.tilt[e])
        view = ref.where_to_look(pe, pos, pan, tilt)
        assert int(action.view[e]) == view and int(after.view_log[e, 0]) == view
        p_ref, out_ref = ref.after_miss(pe, float(state.p_out[e]), pos, view)
        np.testing.assert_allclose(np.asarray(after.p[e]), p_ref, rtol=2e-4, atol=1e-12)
        assert float(after.p_out[e]) == pytest.approx(out_ref, rel=1e-4)
        assert float(after.time_s[e]) == pytest.approx(ref.look_costs(pan, tilt)[view], rel=1e-6)
    assert 0 < moves < 40  # both kinds of decision were compared


@dataclasses.dataclass(frozen=True)
class SweepInOrder:
    """A policy written outside the library: never moves, looks at view (looks so far) mod V."""

    name = "sweep-in-order"

    def decide(self, state, scores, world, config, params):
        v = scores.detect.shape[-1]
        return sim.Action(move=jnp.bool_(False), position=state.position, view=state.actions % v)


def test_a_policy_written_outside_the_library_plugs_into_run_episodes(
    coarse_room, coarse_config, params, fresh_seed
):
    key = jax.random.PRNGKey(fresh_seed)
    res = as_np(
        sim.run_episodes(key, coarse_room, coarse_config, params, 24, policy=SweepInOrder())
    )
    v = num_views(coarse_config, Params())
    for e in range(24):
        k = res["actions"][e]
        assert res["view_log"][e][:k].tolist() == [i % v for i in range(k)]
        assert (
            res["moves"][e] == 0 and (res["position_log"][e][:k] == res["start_position"][e]).all()
        )
    greedy = as_np(sim.run_episodes(key, coarse_room, coarse_config, params, 24))
    assert not np.array_equal(greedy["view_log"], res["view_log"])
    with pytest.raises(ConfigError, match="decide"):
        sim.run_episodes(key, coarse_room, coarse_config, params, 4, policy=object())
