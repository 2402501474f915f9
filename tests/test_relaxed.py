"""Relaxed searches (jaxsearch.sim.relaxed, jaxsearch.policies.RelaxedGreedy): the
straight-through forward pass is the hard search bit for bit; the soft one equals its NumPy
oracle and tends to the hard decisions as the temperature falls; gradients through the
decisions equal finite differences and stay finite over a whole budget."""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import sim, tuning
from jaxsearch.config import (
    DEFAULT_OPTIONS,
    ConfigError,
    DetectionProfile,
    ExecOptions,
    Params,
    StaticConfig,
)
from jaxsearch.params import canonical_params, field_names, with_fields
from jaxsearch.policies import GREEDY, RELAXED, RelaxedGreedy
from jaxsearch.reference import ReferenceSearch, soft_outcome
from jaxsearch.scene_world import load_world
from jaxsearch.sim.expected import miss_search, outcome_of_looks
from jaxsearch.sim.relaxed import relaxed_outcomes, relaxed_search, relaxed_with_tables
from jaxsearch.viewtables import build_view_tables

WEAK_TRUTH = Params(truth=DetectionProfile(b_max=0.45))  # several looks matter
STATE_FIELDS = (
    "p", "p_out", "time_s", "distance_m", "view_log", "position_log", "actions", "moves",
    "pan", "tilt", "position", "done",
)  # fmt: skip


def _inputs(world, config, seed, n, params=WEAK_TRUTH):
    prm = canonical_params(params)
    draws = sim.draw_episodes(jax.random.PRNGKey(seed), world, config, prm, n)
    return prm, sim.view_tables(world, config, prm), draws


def test_straight_through_is_the_hard_search_bit_for_bit(coarse_room, coarse_config, fresh_seed):
    """16 episodes: the straight-through all-miss search's states (belief, costs, logs) are
    the hard loop's exactly, at a low and a high temperature, and its expected outcome is
    :func:`jaxsearch.sim.expected_outcomes`' (the looks' truth b to float32 rounding: the
    truth's function is compiled in two programs)."""
    prm, tables, draws = _inputs(coarse_room, coarse_config, fresh_seed, 16)
    hard, _, _ = jax.jit(
        lambda d: miss_search(d, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, GREEDY)
    )(draws)
    for temperature in (0.01, 1.0):
        policy = RelaxedGreedy(temperature, "straight_through")
        final = jax.jit(
            lambda d, pol=policy: relaxed_search(
                d, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, pol
            )[0]
        )(draws)
        for name in STATE_FIELDS:
            np.testing.assert_array_equal(
                np.asarray(getattr(final, name)), np.asarray(getattr(hard, name)), err_msg=name
            )
    key = jax.random.PRNGKey(fresh_seed)
    want = sim.expected_outcomes(key, coarse_room, coarse_config, WEAK_TRUTH, 16)
    got = relaxed_outcomes(key, coarse_room, coarse_config, WEAK_TRUTH, 16, policy=RELAXED)
    np.testing.assert_array_equal(np.asarray(got.looks), np.asarray(want.looks))
    np.testing.assert_array_equal(np.asarray(got.look_time_s), np.asarray(want.look_time_s))
    for name in ("look_b", "found_by", "p_found", "all_time_s"):  # b: the truth compiled twice
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-6, atol=1e-7)


def test_the_soft_search_equals_its_numpy_oracle(coarse_room, coarse_config, fresh_seed):
    """12 episodes at temperature 0.5: the same decisions (views, positions, moves) as the
    float64 oracle, and P(found), the expected time and the survival curve within float32's
    error (measured at 0.1 too: within 4e-5; the mixture's dynamics amplify rounding more at
    low temperature)."""
    key = jax.random.PRNGKey(fresh_seed)
    prm, tables, draws = _inputs(coarse_room, coarse_config, fresh_seed, 12)
    ref = ReferenceSearch(coarse_room, coarse_config, WEAK_TRUTH)
    for temperature, tol in ((0.5, 1e-4),):
        policy = RelaxedGreedy(temperature, "soft")
        final, *_ = relaxed_search(
            draws, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, policy
        )
        out = relaxed_with_tables(
            key, coarse_room, tables, prm, jnp.arange(12, dtype=jnp.int32), coarse_config,
            policy=policy, candidates=sim.target_sites(coarse_room, coarse_config),
        )  # fmt: skip
        for i in range(12):
            want = soft_outcome(
                ref, int(draws.start_position[i]), int(draws.target_index[i]),
                float(draws.target_yaw[i]), temperature,
            )  # fmt: skip
            looks = len(want["views"])
            assert int(out.looks[i]) == looks, (temperature, i)
            assert list(np.asarray(final.view_log[i][:looks])) == want["views"], (temperature, i)
            assert list(np.asarray(final.position_log[i][:looks])) == want["positions"]
            assert int(final.moves[i]) == want["moves"]
            np.testing.assert_allclose(out.found_by[i], want["found_by"], atol=tol)
            assert math.isclose(float(out.p_found[i]), want["p_found"], abs_tol=tol)
            assert math.isclose(float(out.all_time_s[i]), want["all_time_s"], rel_tol=tol)


def test_low_temperature_soft_decisions_are_the_hard_ones(coarse_room, coarse_config, fresh_seed):
    """At temperature 1e-3 the soft search takes the hard search's look (view and position) at
    >= 95% of the looks of 24 episodes (measured: all of them), and its belief stays a
    distribution: non-negative, summing to 1 with p_out."""
    prm, tables, draws = _inputs(coarse_room, coarse_config, fresh_seed, 24)
    hard, _, _ = miss_search(
        draws, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, GREEDY
    )
    policy = RelaxedGreedy(1e-3, "soft")
    final, look_b, *_ = relaxed_search(
        draws, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, policy
    )
    same = (np.asarray(final.view_log) == np.asarray(hard.view_log)) & (
        np.asarray(final.position_log) == np.asarray(hard.position_log)
    )
    assert same.mean() >= 0.95, same.mean()
    p = np.asarray(final.p)
    assert (p >= 0).all() and (np.asarray(look_b) >= 0).all() and (np.asarray(look_b) <= 1).all()
    np.testing.assert_allclose(p.sum(1) + np.asarray(final.p_out), 1.0, atol=1e-5)


GRAD_FIELDS = (
    "theta_move", "look_time_s", "speed_m_per_s", "pan_time_s_per_rad", "p_out",
    "model.b_max", "model.sigma_d_m", "truth.b_max",
)  # fmt: skip
LOW = np.array([0.02, 30.0, 0.2, 0.5, 0.02, 0.6, 0.8, 0.3])
HIGH = np.array([0.15, 90.0, 0.6, 3.0, 0.2, 0.99, 2.5, 0.9])


def _objective(world, config, draws, policy):
    """(x, actions) -> (mean P(found) - mean time / 1 h, hard actions): the relaxed search with
    the view tables built from x's model profile, along ``actions`` when given."""
    n = draws.start_position.shape[0]
    base = canonical_params(WEAK_TRUTH)

    def value(x, actions=None):
        prm = with_fields(base, dict(zip(GRAD_FIELDS, x, strict=True)))
        tables = build_view_tables(world, config, prm.model, prm.view)
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(9), i))(jnp.arange(n))
        final, look_b, times, dists, taken, log_prob = relaxed_search(
            draws, world, tables, config, prm, DEFAULT_OPTIONS, policy, actions, keys
        )
        out = jax.vmap(outcome_of_looks)(jnp.arange(n), look_b, times, dists, final.actions)
        f = out.p_found - out.all_time_s / 3600.0
        if policy.mode == "score_function":
            return tuning.score_function_surrogate(f, log_prob), taken
        return jnp.mean(f), taken

    return value


def test_gradients_through_decisions_equal_finite_differences(
    coarse_room, coarse_config, fresh_seed
):
    """Soft mode at temperature 0.5, a random parameter point, 8 episodes: d objective /
    d (theta_move, look time, speed, slew rate, p_out, the model's b_max and sigma_d, the
    truth's b_max) equals central finite differences (step 1e-3 of each value) of the same
    relaxed search along the same hard decisions, within 3% of the largest sensitivity
    (measured: within 0.5% but for the slew rate's, the smallest).  (The objective's
    decisions are piecewise constant in the parameters, and an argmax has no derivative, so
    its gradient is that of the search along its decisions.)"""
    rng = np.random.default_rng(fresh_seed)
    policy = RelaxedGreedy(0.5, "soft")
    for point in range(1):
        draws = sim.draw_episodes(
            jax.random.PRNGKey(fresh_seed + point), coarse_room, coarse_config, WEAK_TRUTH, 8
        )
        value = _objective(coarse_room, coarse_config, draws, policy)
        x0 = jnp.asarray(LOW + rng.random(len(LOW)) * (HIGH - LOW), jnp.float32)
        grad = np.asarray(jax.jit(jax.grad(lambda x, v=value: v(x)[0]))(x0))
        taken = jax.jit(value)(x0)[1]
        along = jax.jit(lambda x, v=value, a=taken: v(x, a)[0])
        fd = np.zeros(len(LOW))
        for i in range(len(LOW)):
            h = 1e-3 * float(x0[i])
            step = jnp.zeros(len(LOW)).at[i].set(h)
            fd[i] = (float(along(x0 + step)) - float(along(x0 - step))) / (2 * h)
        scale = np.asarray(x0)  # sensitivities to a relative change
        err = np.abs(grad - fd) * scale
        assert np.isfinite(grad).all()
        assert err.max() <= 0.03 * np.abs(fd * scale).max() + 1e-6, (point, grad, fd)


@pytest.mark.parametrize("mode", ["straight_through", "score_function"])
def test_gradients_are_finite_over_a_whole_budget(mode, fresh_seed):
    """60 looks (up to 120 iterations, each checkpointed), the default temperature, 4 episodes
    in the room at 100 mm: every gradient is finite and some non-zero, and the second call
    does not compile again (soft mode's were finite too; its gradients are checked against
    finite differences above)."""
    config = StaticConfig(voxel_size_m=0.1, max_actions=60)
    world = load_world("room", config)
    draws = sim.draw_episodes(jax.random.PRNGKey(fresh_seed), world, config, WEAK_TRUTH, 4)
    value = _objective(world, config, draws, RelaxedGreedy(0.1, mode))
    grad_fn = jax.jit(jax.grad(lambda x: value(x)[0]))
    x0 = jnp.asarray((LOW + HIGH) / 2, jnp.float32)
    grad = np.asarray(grad_fn(x0))
    assert np.isfinite(grad).all() and np.abs(grad).max() > 0, grad
    grad_fn(x0 * 1.01).block_until_ready()
    assert grad_fn._cache_size() == 1


def test_relaxed_outcomes_compile_once(coarse_room, coarse_config):
    """Other parameters and another first episode reuse the compilation."""
    relaxed_outcomes(jax.random.PRNGKey(0), coarse_room, coarse_config, WEAK_TRUTH, 4)
    size = relaxed_with_tables._cache_size()
    relaxed_outcomes(
        jax.random.PRNGKey(1), coarse_room, coarse_config, WEAK_TRUTH.replace(theta_move=0.1), 4,
        first_episode=9,
    )  # fmt: skip
    assert relaxed_with_tables._cache_size() == size


def test_bad_arguments_are_refused(coarse_room, coarse_config):
    """One-line ConfigErrors naming the field and what is allowed."""
    key = jax.random.PRNGKey(0)
    with pytest.raises(ConfigError, match=r"temperature = 0.*allowed 1e-4\.\.1e3"):
        RelaxedGreedy(temperature=0.0)
    with pytest.raises(ConfigError, match="mode = 'hard'.*straight_through, soft"):
        RelaxedGreedy(mode="hard")
    unknown = StaticConfig(voxel_size_m=0.1, max_actions=10, boundaries="unknown")
    with pytest.raises(ConfigError, match="boundaries = 'unknown'.*allowed 'known'"):
        relaxed_outcomes(key, coarse_room, unknown, WEAK_TRUTH, 2)
    with pytest.raises(ConfigError, match="view_layout = 'sparse'"):
        relaxed_outcomes(
            key, coarse_room, coarse_config, WEAK_TRUTH, 2,
            options=ExecOptions(view_layout="sparse"),
        )  # fmt: skip
    with pytest.raises(ConfigError, match="Greedy has no weights method"):
        relaxed_outcomes(key, coarse_room, coarse_config, WEAK_TRUTH, 2, policy=GREEDY)
    with pytest.raises(ConfigError, match=r"field\(s\) \['model.bmax'\] unknown; allowed"):
        with_fields(WEAK_TRUTH, {"model.bmax": 0.5})


def test_with_fields_replaces_dotted_fields():
    """Top-level and nested fields; the rest unchanged; every field is named."""
    prm = with_fields(WEAK_TRUTH, {"theta_move": 0.2, "model.b_max": 0.7, "truth.sigma_d_m": 2})
    assert prm.theta_move == 0.2 and prm.model.b_max == 0.7 and prm.truth.sigma_d_m == 2
    assert prm.truth.b_max == 0.45 and prm.model.sigma_d_m == WEAK_TRUTH.model.sigma_d_m
    names = field_names(WEAK_TRUTH)
    assert "attention.kappa" in names and "truth.hidden_rate" in names and "p_out" in names


def test_the_documented_example_runs():
    """docs/relaxed.md's example: a value and a finite, non-zero gradient."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "relaxed.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    printed = []
    exec(compile(code, "docs/relaxed.md", "exec"), {"print": printed.append})  # noqa: S102
    value, grad = (float(x) for x in printed[0])
    assert 0.0 < value <= 1.0 and math.isfinite(grad) and grad != 0.0


def test_the_score_function_surrogate_is_unbiased_on_a_toy(fresh_seed):
    """Decisions x ~ Bernoulli(sigmoid(a)) with f(x) = c_x + d a: the mean gradient of the
    surrogate over 200 000 samples equals d/da E[f] = sigmoid'(a) (c_1 - c_0) + d within 5
    standard errors (the leave-one-out baseline keeps it unbiased)."""
    rng = np.random.default_rng(fresh_seed)
    a0, c0, c1, d = (float(x) for x in rng.normal(size=4))
    n, reps = 20_000, 10
    keys = jax.random.split(jax.random.PRNGKey(fresh_seed), reps)

    def estimate(key):
        x = jax.random.uniform(key, (n,)) < jax.nn.sigmoid(a0)

        def surrogate(a):
            p = jax.nn.sigmoid(a)
            log_prob = jnp.where(x, jnp.log(p), jnp.log1p(-p))
            return tuning.score_function_surrogate(jnp.where(x, c1, c0) + d * a, log_prob)

        return jax.grad(surrogate)(jnp.float32(a0))

    grads = np.asarray(jax.vmap(estimate)(keys), np.float64)
    s = 1.0 / (1.0 + math.exp(-a0))
    want = s * (1 - s) * (c1 - c0) + d
    se = grads.std(ddof=1) / math.sqrt(reps)
    assert abs(grads.mean() - want) <= 5 * se + 1e-6, (grads.mean(), want, se)


def test_score_function_searches_draw_their_decisions(coarse_room, coarse_config, fresh_seed):
    """At temperature 1e-3 an episode whose drawn path has probability > 0.9 is greedy's
    exactly: each of its draws then had probability > 0.9, so it was the weights' argmax, which
    is greedy's choice (greedy's tie rule is 1e-5 relative, a weight ratio of 0.99 at this T);
    and most episodes are such (a near-tie, within T of a log-utility, is a fair draw of either
    side, and cascades: 29 of 400 episodes over 25 seeds drew one; at that rate fewer than 8
    sharp of 16 has odds of about 4e-7).  At 0.5 the draws differ somewhere and the
    log-probability is negative; never positive; at 0.5 episode i's draws depend only on the
    keys and i (a sub-range gives the same), and a second call gives the same."""
    key = jax.random.PRNGKey(fresh_seed)
    prm, tables, draws = _inputs(coarse_room, coarse_config, fresh_seed, 16)
    hard, _, _ = miss_search(
        draws, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, GREEDY
    )
    sites = sim.target_sites(coarse_room, coarse_config)
    ids = jnp.arange(16, dtype=jnp.int32)
    for temperature in (1e-3, 0.5):
        policy = RelaxedGreedy(temperature, "score_function")
        keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(ids)
        final, *_, log_prob = relaxed_search(
            draws, coarse_room, tables, coarse_config, prm, DEFAULT_OPTIONS, policy,
            sample_keys=keys,
        )  # fmt: skip
        same = np.asarray(final.view_log) == np.asarray(hard.view_log)
        if temperature == 1e-3:
            sharp = np.asarray(log_prob) > np.log(0.9)
            path = same.all(1) & (final.position_log == hard.position_log).all(1)
            assert (path | ~sharp).all() and sharp.sum() >= 8, (log_prob, same.mean(1))
        else:
            assert not same.all() and (np.asarray(log_prob) < 0).all()
        assert (np.isfinite(log_prob) & (np.asarray(log_prob) <= 0)).all(), log_prob
    # at 0.5, where the draws decide (each temperature is a program of its own)
    policy = RelaxedGreedy(0.5, "score_function")
    run = lambda e: relaxed_with_tables(  # noqa: E731
        key, coarse_room, tables, prm, e, coarse_config, policy=policy, candidates=sites,
        sample_key=jax.random.PRNGKey(3),
    )  # fmt: skip
    whole, tail = run(ids), run(ids[10:])
    np.testing.assert_array_equal(np.asarray(whole.log_prob[10:]), np.asarray(tail.log_prob))
    np.testing.assert_array_equal(np.asarray(run(ids).p_found), np.asarray(whole.p_found))
