"""Exact expected outcomes (jaxsearch.sim.expected): against the NumPy reference, against the
hard simulator's outcomes over many detection draws of the same placements, and their
invariants."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import boundaries, sim
from jaxsearch.config import (
    AttentionParams,
    ConfigError,
    DetectionProfile,
    Params,
    StaticConfig,
)
from jaxsearch.params import canonical_params
from jaxsearch.policies import GREEDY
from jaxsearch.reference import ReferenceSearch, expected_outcome
from jaxsearch.reference.boundaries import ReferenceUnknownSearch
from jaxsearch.scene_world import load_world

# a truth less sure than the model (a study variable): several looks matter, p_found < 1
WEAK_TRUTH = Params(truth=DetectionProfile(b_max=0.45))


def as_np(tree):
    return jax.tree.map(np.asarray, tree)


def _check_against_reference(ex, ref, draws, n):
    for i in range(n):
        want = expected_outcome(
            ref, int(draws.start_position[i]), int(draws.target_index[i]),
            float(draws.target_yaw[i]),
        )  # fmt: skip
        looks = len(want["look_b"])
        assert int(ex.looks[i]) == looks, f"episode {i}"
        np.testing.assert_allclose(ex.look_b[i][:looks], want["look_b"], atol=2e-6)
        assert (ex.look_b[i][looks:] == 0).all()
        np.testing.assert_allclose(ex.found_by[i], want["found_by"], atol=1e-5)
        out = want["outcome"]
        np.testing.assert_allclose(ex.look_time_s[i][:looks], out.look_time_s, rtol=1e-5)
        np.testing.assert_allclose(ex.look_distance_m[i][:looks], out.look_distance_m, atol=1e-4)
        names = ("actions", "time_s", "distance_m", "all_actions", "all_time_s", "all_distance_m")
        for name in names:
            got, exp = float(getattr(ex, name)[i]), want[name]
            if math.isnan(exp):
                assert math.isnan(got), (i, name)
            else:
                assert math.isclose(got, exp, rel_tol=1e-4, abs_tol=1e-4), (i, name, got, exp)


def test_the_curve_equals_the_references(coarse_room, coarse_config, fresh_seed):
    """40 episodes in the built-in room at 100 mm, the truth weaker than the model, every look
    of the budget: the same looks (their b), times, distances, P(found within look k) and
    expected outcomes as the NumPy reference's all-miss search (float32 against float64)."""
    key = jax.random.PRNGKey(fresh_seed)
    ex = as_np(sim.expected_outcomes(key, coarse_room, coarse_config, WEAK_TRUTH, 40))
    draws = as_np(sim.draw_episodes(key, coarse_room, coarse_config, WEAK_TRUTH, 40))
    _check_against_reference(ex, ReferenceSearch(coarse_room, coarse_config, WEAK_TRUTH), draws, 40)
    assert ((ex.p_found > 0.0) & (ex.p_found < 0.99)).sum() >= 10  # the weak truth misses


def test_the_curve_with_unknown_boundaries_equals_the_references(fresh_seed):
    """The same with unknown boundaries (primary scan, map, region), 16 episodes."""
    cfg = StaticConfig(voxel_size_m=0.1, max_actions=24, boundaries="unknown")
    world = boundaries.with_map(load_world("room", cfg), cfg)
    key = jax.random.PRNGKey(fresh_seed)
    ex = as_np(sim.expected_outcomes(key, world, cfg, WEAK_TRUTH, 16))
    draws = as_np(sim.draw_episodes(key, world, cfg, WEAK_TRUTH, 16))
    _check_against_reference(ex, ReferenceUnknownSearch(world, cfg, WEAK_TRUTH), draws, 16)


def test_the_hard_simulator_draws_from_the_curve(coarse_room, coarse_config, fresh_seed):
    """Six placements, each searched 400 times by the hard simulator with fresh detection
    draws: each search that finds the target at look k ends at the curve's time and distance
    of look k; those that do not find it take every look of the all-miss search and end at its
    time; the empirical P(found within look k), the mean looks of the found searches and the
    mean time of all searches agree with the curve within 5 standard errors (binomial, and the
    curve's own spread)."""
    cfg, prm, reps = coarse_config, WEAK_TRUTH, 400
    key = jax.random.PRNGKey(fresh_seed)
    placements = sim.draw_episodes(key, coarse_room, cfg, prm, 6)
    ex = as_np(sim.expected_outcomes(key, coarse_room, cfg, prm, 6))
    draws = jax.tree.map(lambda x: jnp.repeat(x, reps, axis=0), placements)
    u = jax.random.uniform(jax.random.fold_in(key, 7), draws.detect_u.shape)
    draws = sim.Draws(**{**vars(draws), "detect_u": u})
    tables = sim.view_tables(coarse_room, cfg, prm)
    run = jax.jit(
        lambda d: sim.run_batch(d, coarse_room, tables, cfg, prm, sim.DEFAULT_OPTIONS, GREEDY)
    )
    final = as_np(run(draws))
    # the curve's sums of up to K float32 terms are off by at most K eps |sum| (where a
    # placement's outcome is certain, e.g. b = 1 at look 17, its spread is 0 and this is all)
    rounding = lambda x: cfg.max_actions * np.finfo(np.float32).eps * abs(float(x))
    for i in range(6):
        rows = slice(i * reps, (i + 1) * reps)
        found, looks = final.found[rows], final.actions[rows]
        at = looks[found] - 1
        np.testing.assert_allclose(final.time_s[rows][found], ex.look_time_s[i][at], rtol=1e-5)
        np.testing.assert_allclose(
            final.distance_m[rows][found], ex.look_distance_m[i][at], atol=1e-4
        )
        assert (looks[~found] == ex.looks[i]).all()
        end = ex.look_time_s[i][ex.looks[i] - 1]
        np.testing.assert_allclose(final.time_s[rows][~found], end, rtol=1e-5)
        p_at = np.diff(np.concatenate([[0.0], ex.found_by[i]]))
        t = np.nan_to_num(ex.look_time_s[i])
        second = (p_at * t**2).sum() + (1 - ex.p_found[i]) * end**2
        se_all = math.sqrt(max(second - ex.all_time_s[i] ** 2, 0.0) / reps)
        mean_time = final.time_s[rows].mean()
        assert abs(mean_time - ex.all_time_s[i]) <= 5 * se_all + rounding(ex.all_time_s[i]), i
        curve = ex.found_by[i]
        emp = np.array([(found & (looks <= k + 1)).mean() for k in range(cfg.max_actions)])
        se = np.sqrt(curve * (1 - curve) / reps)
        assert (np.abs(emp - curve) <= 5 * se + rounding(1.0)).all(), (i, emp, curve)
        if found.sum() >= 30:
            p_at = np.diff(np.concatenate([[0.0], curve]))
            ks = np.arange(1, cfg.max_actions + 1)
            var = (p_at * ks**2).sum() / curve[-1] - ex.actions[i] ** 2
            se_mean = math.sqrt(max(var, 0.0) / found.sum())
            tol = 5 * se_mean + rounding(ex.actions[i])
            assert abs(looks[found].mean() - ex.actions[i]) <= tol, i


def test_invariants_chunks_and_one_compilation(coarse_room, coarse_config, fresh_seed):
    """P(found within look k) rises from 0 to p_found and stays in [0, 1]; the chance of
    finding at each look sums to p_found; the looks' times rise; episode i depends only on the
    seed and i (two chunks, or other slots, give the same curves); new params and a new
    first episode reuse the compilation."""
    cfg = coarse_config.replace(max_actions=19)  # a config no other test uses
    key = jax.random.PRNGKey(fresh_seed)
    sim.expected_with_tables.clear_cache()
    first = as_np(sim.expected_outcomes(key, coarse_room, cfg, Params(), 6))
    second = as_np(sim.expected_outcomes(key, coarse_room, cfg, WEAK_TRUTH, 6, first_episode=6))
    assert sim.expected_with_tables._cache_size() == 1  # one per number of episodes
    whole = as_np(sim.expected_outcomes(key, coarse_room, cfg, WEAK_TRUTH, 12))
    np.testing.assert_array_equal(second.found_by, whole.found_by[6:])
    np.testing.assert_array_equal(second.episode, np.arange(6, 12))
    assert (first.p_found >= whole.p_found[:6] - 1e-6).all()  # the sure truth finds more
    options = sim.DEFAULT_OPTIONS.replace(slots=5)
    slotted = as_np(sim.expected_outcomes(key, coarse_room, cfg, WEAK_TRUTH, 12, options=options))
    np.testing.assert_array_equal(slotted.found_by, whole.found_by)
    fb = whole.found_by
    assert (fb >= 0).all() and (fb <= 1).all() and (np.diff(fb, axis=1) >= -1e-7).all()
    np.testing.assert_array_equal(whole.p_found, fb[:, -1])
    miss_before = np.concatenate([np.ones((12, 1)), 1 - fb[:, :-1]], axis=1)
    np.testing.assert_allclose((whole.look_b * miss_before).sum(1), whole.p_found, atol=1e-5)
    for i in range(12):
        t = whole.look_time_s[i][: whole.looks[i]]
        assert (np.diff(t) > 0).all() and np.isnan(whole.look_time_s[i][whole.looks[i] :]).all()


def test_bad_arguments_are_refused(coarse_room, coarse_config):
    """The run's checks, naming the field: attention needs frames; episodes >= 1."""
    key = jax.random.PRNGKey(0)
    with pytest.raises(ConfigError, match="num_episodes"):
        sim.expected_outcomes(key, coarse_room, coarse_config, Params(), 0)
    on = Params(attention=AttentionParams(enabled=True))
    with pytest.raises(ConfigError, match="attention.enabled"):
        sim.expected_outcomes(key, coarse_room, coarse_config, on, 2)


def test_monte_carlo_rows_carry_the_expectation_and_resume(coarse_room, coarse_config, tmp_path):
    """``run_monte_carlo(expected=True)`` (``jaxsearch run --expected``): each row carries its
    episode's p_found and expected actions, time and distance, the same as
    :func:`sim.expected_outcomes` of the run's key; chunks resume to the same rows, and the
    checkpoints of a run without the columns are not reused for one with them."""
    from jaxsearch import results
    from jaxsearch.montecarlo import run_monte_carlo

    cfg, prm = coarse_config, WEAK_TRUTH
    folder = tmp_path / "chunks"
    cols = run_monte_carlo(coarse_room, cfg, prm, 12, 5, chunk=8, progress=False,
                           checkpoint_dir=folder, expected=True)  # fmt: skip
    ex = as_np(sim.expected_outcomes(sim.run_key(5), coarse_room, cfg, prm, 12))
    np.testing.assert_array_equal(cols["p_found"], ex.p_found.astype(np.float64))
    np.testing.assert_array_equal(cols["expected_time_s"], ex.time_s.astype(np.float64))
    again = run_monte_carlo(coarse_room, cfg, prm, 12, 5, chunk=8, progress=False,
                            checkpoint_dir=folder, resume=True, expected=True)  # fmt: skip
    for name in results.EXPECTED_COLUMNS:
        np.testing.assert_array_equal(again[name], cols[name])
    with pytest.raises(ValueError, match="other expected"):
        run_monte_carlo(coarse_room, cfg, prm, 12, 5, chunk=8, progress=False,
                        checkpoint_dir=folder, resume=True)  # fmt: skip
    summary = results.summarize_expected(cols)
    assert math.isclose(summary["success"][0], float(np.mean(cols["p_found"])), rel_tol=1e-12)
    assert "exact expectation" in results.format_expected(summary)


def test_the_ratio_estimator_by_hand():
    """sum(num) / sum(den) with its delta-method interval, on three hand-made episodes: R =
    6 / 4; residuals num - R den = (-0.5, 0.5, 0), sd 0.5; half width 1.96 * 0.5 /
    (sqrt(3) * 4 / 3)."""
    from jaxsearch.results import ratio_ci95

    r, lo, hi = ratio_ci95(np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0, 2.0]))
    half = 1.96 * 0.5 / (math.sqrt(3) * 4 / 3)
    assert math.isclose(r, 1.5) and math.isclose(hi - r, half) and math.isclose(r - lo, half)
    assert all(math.isnan(v) for v in ratio_ci95(np.array([1.0]), np.array([0.0])))


def test_the_variance_experiment_measures_both_estimators(tmp_path):
    """experiments/expected_variance.py at a tiny size: both estimators of every quantity,
    their half-widths and spreads over the runs, the ratios and the compute ratio, in JSON."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "expected_variance.py"
    spec = importlib.util.spec_from_file_location("expected_variance", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "v.json"
    args = ["--runs", "3", "--episodes", "16", "--max-actions", "12", "--json", str(out)]
    assert script.main(args) == 0
    record = json.loads(out.read_text())
    assert record["runs"] == 3 and record["compute_ratio_expected_to_hard"] > 0
    for q in ("success", "actions", "time_s"):
        row = record["quantities"][q]
        assert row["hard"]["half_width"] > 0 and row["expected"]["half_width"] > 0
        assert math.isclose(
            row["half_width_ratio"], row["expected"]["half_width"] / row["hard"]["half_width"]
        )


def test_the_curve_is_differentiable_in_the_truths_parameters(
    coarse_room, coarse_config, fresh_seed
):
    """d mean(p_found) / d (truth's b_max, sigma_d_m, alpha_plateau_rad), the looks held
    (they are the model's, not the truth's), equals central finite differences of the same
    function within 2%, and is finite.  The step is 1e-3 for each: the truncation error
    h^2 f'(3) / 6 grows fast with h where b falls off steeply with the facing angle (seed
    216539134: 3.5% at h = 1e-2, 0.3% at 1e-3, converging to the gradient), and the float32
    rounding of mean p_found (about 0.5) costs 2 ulp / 2h = 6e-5, inside abs_tol 2e-4."""
    cfg = coarse_config
    key = jax.random.PRNGKey(fresh_seed)
    base = WEAK_TRUTH
    tables = sim.view_tables(coarse_room, cfg, base)
    episodes = jnp.arange(8, dtype=jnp.int32)

    def mean_found(x):
        truth = dataclasses.replace(base.truth, b_max=x[0], sigma_d_m=x[1], alpha_plateau_rad=x[2])
        prm = canonical_params(base.replace(truth=truth))
        ex = sim.expected_with_tables(key, coarse_room, tables, prm, episodes, cfg)
        return jnp.mean(ex.p_found)

    x = jnp.asarray([0.45, 1.0, 0.35], jnp.float32)
    grad = np.asarray(jax.grad(mean_found)(x))
    assert np.isfinite(grad).all() and np.abs(grad).max() > 0
    h = np.array([1e-3, 1e-3, 1e-3], np.float32)
    for i in range(3):
        step = jnp.zeros(3).at[i].set(h[i])
        fd = (float(mean_found(x + step)) - float(mean_found(x - step))) / (2 * h[i])
        assert math.isclose(grad[i], fd, rel_tol=0.02, abs_tol=2e-4), (i, grad[i], fd)
