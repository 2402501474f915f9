import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsearch import belief
from jaxsearch.belief import (
    bayes_update,
    bayes_update_entries,
    check_belief,
    to_grid,
    total_mass,
    uniform_prior,
)
from jaxsearch.errors import ConfigError


def eq2_float64(p, p_out, b):
    """Independent float64 transcription of eq. (2)."""
    p, b = np.asarray(p, np.float64), np.asarray(b, np.float64)
    denom = p_out + np.sum(p * (1 - b))
    return p * (1 - b) / denom, p_out / denom


def random_belief(rng, shape, p_out):
    p = rng.random(shape) ** 3
    p = p / p.sum() * (1 - p_out)
    return p.astype(np.float32)


def test_eq2_matches_float64_formula_on_random_grids(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    for shape in [(7,), (5, 4, 3), (20, 15, 8), (1000,)]:
        p_out = float(rng.uniform(0, 0.5))
        p = random_belief(rng, shape, p_out)
        b = (rng.random(shape) * (rng.random(shape) < 0.3)).astype(np.float32)
        got_p, got_out = bayes_update(jnp.asarray(p), jnp.float32(p_out), jnp.asarray(b))
        want_p, want_out = eq2_float64(p, p_out, b)
        assert got_p.shape == shape
        np.testing.assert_allclose(np.asarray(got_p), want_p, rtol=2e-5, atol=1e-9)
        np.testing.assert_allclose(float(got_out), want_out, rtol=2e-5)


def test_eq2_from_nonzero_entries_matches_the_dense_formula(fresh_seed):
    """The sparse tables' update: b given as (index, value) entries, padding indices >= A."""
    rng = np.random.default_rng(fresh_seed)
    for n in (1, 30, 5000):
        p_out = float(rng.uniform(0, 0.5))
        p = random_belief(rng, (n,), p_out)
        k = int(rng.integers(0, n + 1))
        index = np.sort(rng.choice(n, k, replace=False)).astype(np.int32)
        value = rng.uniform(0.01, 1.0, k).astype(np.float32)
        pad = int(rng.integers(0, 50))
        index = np.concatenate([index, np.full(pad, n, np.int32)])  # dropped, as in the tables
        value = np.concatenate([value, rng.random(pad).astype(np.float32)])
        b = np.zeros(n, np.float32)
        b[index[:k]] = value[:k]
        got_p, got_out = jax.jit(bayes_update_entries)(
            jnp.asarray(p), jnp.float32(p_out), jnp.asarray(index), jnp.asarray(value)
        )
        want_p, want_out = eq2_float64(p, p_out, b)
        np.testing.assert_allclose(np.asarray(got_p), want_p, rtol=2e-5, atol=1e-9)
        np.testing.assert_allclose(float(got_out), want_out, rtol=2e-5)


def test_eq2_is_jittable_and_vmappable(fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    p = np.stack([random_belief(rng, (50,), 0.1) for _ in range(4)])
    b = rng.random((4, 50)).astype(np.float32)
    po = np.full(4, 0.1, np.float32)
    got_p, got_out = jax.jit(jax.vmap(bayes_update))(p, po, b)
    for i in range(4):
        want_p, want_out = eq2_float64(p[i], 0.1, b[i])
        np.testing.assert_allclose(np.asarray(got_p[i]), want_p, rtol=2e-5, atol=1e-9)
        np.testing.assert_allclose(float(got_out[i]), want_out, rtol=2e-5)


@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 400),
    steps=st.integers(100, 400),
    p_out=st.floats(0.0, 0.9),
    b_max=st.floats(0.0, 1.0),
)
def test_mass_conserved_nonnegative_and_looked_region_never_gains(seed, n, steps, p_out, b_max):
    rng = np.random.default_rng(seed)
    p, po = uniform_prior(n, p_out)
    bs = (rng.random((steps, n)) * b_max * (rng.random((steps, n)) < 0.4)).astype(np.float32)

    def body(carry, b):
        p, po = carry
        p2, po2 = bayes_update(p, po, b)
        looked = b > 0
        before = jnp.sum(jnp.where(looked, p, 0.0))
        after = jnp.sum(jnp.where(looked, p2, 0.0))
        return (p2, po2), (after - before, total_mass(p2, po2), jnp.min(p2), po2)

    (p, po), (gain, mass, pmin, pos) = jax.lax.scan(body, (p, po), jnp.asarray(bs))
    assert np.all(np.asarray(gain) <= 1e-6)
    np.testing.assert_allclose(np.asarray(mass), 1.0, atol=1e-4)
    assert np.all(np.asarray(pmin) >= 0) and np.all(np.asarray(pos) >= 0)
    check_belief(p, po)


def test_uniform_prior_and_grid_scatter():
    p, po = uniform_prior(4, 0.2)
    np.testing.assert_allclose(np.asarray(p), 0.2)
    grid = to_grid(p, jnp.array([0, 5, 7, 23]), (2, 3, 4))
    assert grid.shape == (2, 3, 4) and np.isclose(float(grid.sum()), 0.8)
    assert float(grid[0, 1, 1]) == np.float32(0.2) and float(grid[0, 0, 1]) == 0.0


def test_check_belief_rejects_broken_beliefs():
    import pytest

    with pytest.raises(ValueError, match="NaN"):
        check_belief(jnp.array([np.nan, 0.5]), 0.5)
    with pytest.raises(ValueError, match="negative"):
        check_belief(jnp.array([-0.1, 1.0]), 0.1)
    with pytest.raises(ValueError, match="sum"):
        check_belief(jnp.array([0.5, 0.2]), 0.1)


@given(st.integers(1, 60), st.floats(0.0, 0.9), st.integers(0, 2**31 - 1))
@settings(max_examples=40, deadline=None)
def test_update_with_a_given_normalizer_equals_the_summed_one(n, p_out, seed):
    rng = np.random.default_rng(seed)
    p = jnp.asarray(rng.dirichlet(np.ones(n)) * (1 - p_out), jnp.float32)
    b = jnp.asarray(rng.random(n) * 0.95, jnp.float32)
    norm = belief.miss_normalizer(p, jnp.float32(p_out), b)
    want = float(p_out) + np.sum(np.asarray(p, np.float64) * (1 - np.asarray(b, np.float64)))
    np.testing.assert_allclose(float(norm), want, rtol=1e-5)
    for got, ref in zip(
        belief.bayes_update(p, jnp.float32(p_out), b, norm),
        belief.bayes_update(p, jnp.float32(p_out), b),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(ref))


def test_admit_from_outside_gives_each_joining_voxel_its_share(fresh_seed):
    """Against a hand computation on random beliefs: each joining voxel takes p_out / n_outside,
    p_out keeps the rest, the others are untouched, and the total is conserved; batched by vmap
    under jit as in the search loop."""
    rng = np.random.default_rng(fresh_seed)
    a, batch = 500, 6
    region = rng.random((batch, a)) < 0.4
    p = np.where(region, rng.random((batch, a)), 0.0)
    p_out = rng.uniform(0.05, 0.9, batch)
    p *= ((1 - p_out) / p.sum(axis=1))[:, None]
    joining = ~region & (rng.random((batch, a)) < 0.3)
    outside = (~region).sum(axis=1) + rng.integers(0, 200, batch)  # voxels past the grid's A too
    f = jax.jit(jax.vmap(belief.admit_from_outside))
    got_p, got_out = (np.asarray(x, np.float64) for x in f(
        jnp.asarray(p, jnp.float32), jnp.asarray(p_out, jnp.float32), jnp.asarray(joining),
        jnp.asarray(outside, jnp.float32)))  # fmt: skip
    share = p_out / outside
    want_p = np.where(joining, share[:, None], p)
    want_out = p_out - share * joining.sum(axis=1)
    np.testing.assert_allclose(got_p, want_p, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(got_out, want_out, rtol=1e-5)
    np.testing.assert_allclose(got_p.sum(axis=1) + got_out, 1.0, atol=1e-5)
    assert (got_out >= 0).all() and (got_p >= 0).all()
    # all of the outside joins: p_out is used up exactly
    everything = belief.admit_from_outside(
        jnp.asarray(p[0], jnp.float32), jnp.float32(p_out[0]), jnp.asarray(~region[0]),
        jnp.float32((~region[0]).sum()),
    )  # fmt: skip
    assert abs(float(everything[1])) < 1e-6
    assert abs(float(everything[0].sum()) - 1.0) < 1e-5


def test_admit_from_outside_refuses_bad_arguments():
    p = jnp.asarray([0.5, 0.0, 0.0])
    with pytest.raises(ConfigError, match="outside_count = 1 is below the 2 joining"):
        belief.admit_from_outside(p, jnp.float32(0.5), jnp.asarray([False, True, True]), 1)
    with pytest.raises(ConfigError, match="joining voxel already holds mass"):
        belief.admit_from_outside(p, jnp.float32(0.5), jnp.asarray([True, False, False]), 5)
    with pytest.raises(ConfigError, match="joining has shape"):
        belief.admit_from_outside(p, jnp.float32(0.5), jnp.asarray([True, False]), 5)
