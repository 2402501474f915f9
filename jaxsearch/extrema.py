"""The maximum with its lowest index, from two plain reductions.

``jnp.argmax`` reduces (value, index) pairs, which XLA on a CPU runs element by element; a max
followed by a min over the indices that hold it vectorizes, and gives the same index: the
lowest.  In the recognizer (one per template and frame, over up to 17 000 windows) this made a
frame's recognition 2.6-5x faster on the 2-core VM (BENCHMARKS.md); over a short axis (the ray
caster's few geoms per group) argmin was as fast or faster.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["first_max"]


def first_max(x: jax.Array, axis: int = -1) -> tuple[jax.Array, jax.Array]:
    """(max along ``axis``, the lowest index i32 holding it): ``jnp.argmax``'s index for
    arrays without NaN (where the max is NaN the index is ``x.shape[axis]``)."""
    top = jnp.max(x, axis=axis)
    n = x.shape[axis]
    shape = [1] * x.ndim
    shape[axis] = n
    index = jnp.arange(n, dtype=jnp.int32).reshape(shape)
    return top, jnp.min(jnp.where(x == jnp.expand_dims(top, axis), index, n), axis=axis)
