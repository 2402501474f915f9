"""first_max against NumPy's argmax: the same value and the same (lowest) index, ties included."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch.extrema import first_max


@pytest.mark.parametrize(
    "shape, axis", [((17_000,), -1), ((5, 7, 9), 0), ((5, 7, 9), 1), ((4, 33), -1)]
)
def test_first_max_is_argmax_with_ties(shape, axis, fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    # few distinct values: most maxima are tied, so the lowest index must win
    x = rng.integers(-3, 4, size=shape).astype(np.float32)
    top, index = jax.jit(first_max, static_argnums=1)(jnp.asarray(x), axis)
    np.testing.assert_array_equal(np.asarray(top), x.max(axis=axis))
    np.testing.assert_array_equal(np.asarray(index), x.argmax(axis=axis))
    assert np.asarray(index).dtype == np.int32
    y = rng.standard_normal(shape).astype(np.float32)  # distinct values, with -inf
    y.reshape(-1)[::3] = -np.inf
    top, index = first_max(jnp.asarray(y), axis)
    np.testing.assert_array_equal(np.asarray(index), y.argmax(axis=axis))


def test_first_max_of_all_equal_values_is_index_zero():
    top, index = first_max(jnp.full((6,), -1.0))
    assert float(top) == -1.0 and int(index) == 0
