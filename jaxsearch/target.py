"""The target: a cube whose front face carries a 4 x 4 binary code.

The code ``CODE`` (+1 bright, -1 dark; rows top to bottom, columns left to right as a camera
facing the front sees them) is the outer product of (1, 1, -1, -1) down and (1, -1, -1, 1)
across: blocks of two cells survive the blur of a target 12 px wide at 3 m far better than
isolated cells do.  :func:`face_code` is the one definition of that pattern; the renderer paints
it and the recognizer's templates are built from it.  A leaf module (the scenes use the edge).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["CODE", "TARGET_EDGE_M", "face_code"]

TARGET_EDGE_M = 0.3
CODE = (
    (1, -1, -1, 1),
    (1, -1, -1, 1),
    (-1, 1, 1, -1),
    (-1, 1, 1, -1),
)


def face_code(u: jax.Array, v: jax.Array) -> jax.Array:
    """The front face's pattern, +1 (bright) or -1 (dark), at face coordinates u (right) and
    v (up), both in [-1, 1] as seen by a camera facing the front.  Any broadcastable shapes."""
    col = jnp.clip(jnp.floor((u + 1.0) * 2.0), 0, 3).astype(jnp.int32)
    row = jnp.clip(jnp.floor((1.0 - v) * 2.0), 0, 3).astype(jnp.int32)
    return jnp.asarray(CODE, jnp.float32)[row, col]
