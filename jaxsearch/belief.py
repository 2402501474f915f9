"""The belief: p(c_i) over the voxels that may hold the target, plus p_out.

The planner keeps the belief as a flat vector over the scene's target-admissible voxels
(``World.admissible_index``); every other voxel (obstacles, free air far from any surface) holds no
probability, so storing it would only cost bandwidth.  :func:`to_grid` scatters it back to the full
grid for display.  ``bayes_update`` works on any shape.

Invariant: p >= 0, p_out >= 0, sum(p) + p_out = 1.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def uniform_prior(num_voxels: int, p_out: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Uniform prior over ``num_voxels`` admissible voxels with mass 1 - p_out.

    Returns (p: f32[A], p_out: f32[]).
    """
    p_out = jnp.asarray(p_out, jnp.float32)
    p = jnp.full((num_voxels,), 1.0, jnp.float32) * ((1.0 - p_out) / num_voxels)
    return p, p_out


def bayes_update(
    p: jax.Array, p_out: jax.Array, b: jax.Array, norm: jax.Array | None = None
) -> tuple[jax.Array, jax.Array]:
    """Eq. (2) of the paper: the belief after an unsuccessful look.

        p'(c_i) = p(c_i) (1 - b_i) / (p_out + sum_j p(c_j) (1 - b_j)),
        p'_out  = p_out            / (p_out + sum_j p(c_j) (1 - b_j)).

    Args:
        p: f32[...] probability of each voxel (any shape).
        p_out: f32[] probability that the target is outside the region.
        b: f32[...] (same shape as p) detection probability of the look at each voxel.
        norm: f32[] the normalizer p_out + sum_j p(c_j) (1 - b_j), when the caller has it
            (the episode loop takes it from the scores, saving a pass over p); else summed here.
    Returns:
        (p', p'_out) with the shapes of the inputs.
    """
    miss = p * (1.0 - b)
    norm = miss_normalizer(p, p_out, b) if norm is None else norm
    return miss / norm, p_out / norm


def miss_normalizer(p: jax.Array, p_out: jax.Array, b: jax.Array) -> jax.Array:
    """Eq. (2)'s normalizer f32[], p_out + sum_j p(c_j) (1 - b_j) (arguments as
    :func:`bayes_update`)."""
    return p_out + jnp.sum(p * (1.0 - b))


def bayes_update_entries(
    p: jax.Array,
    p_out: jax.Array,
    index: jax.Array,
    value: jax.Array,
    norm: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Eq. (2) with b given by its non-zero entries: b[index] = value, zero elsewhere.

    Args:
        p: f32[A]; p_out: f32[]; index: i32[...] voxel of each entry (each voxel at most once;
            entries with index outside [0, A) are ignored); value: f32[...] b there;
            norm: as in :func:`bayes_update`.
    Returns:
        (p', p'_out), as :func:`bayes_update` with the dense b.
    """
    miss = p.at[index].multiply(1.0 - value, mode="drop")
    norm = miss_normalizer_entries(p, p_out, index, value) if norm is None else norm
    return miss / norm, p_out / norm


def miss_normalizer_entries(
    p: jax.Array, p_out: jax.Array, index: jax.Array, value: jax.Array
) -> jax.Array:
    """:func:`miss_normalizer` with b given by its entries (as :func:`bayes_update_entries`)."""
    return p_out + jnp.sum(p.at[index].multiply(1.0 - value, mode="drop"))


def saliency_update(
    p: jax.Array, p_out: jax.Array, saliency: jax.Array, kappa: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Attention's update (DESIGN.md section 1; the paper gives no rule): a likelihood ratio of
    (1 + kappa s(c)) for each voxel, renormalized together with p_out,

        p'(c_i) = p(c_i) (1 + kappa s_i) / (p_out + sum_j p(c_j) (1 + kappa s_j)),
        p'_out  = p_out                  / (same).

    Args:
        p: f32[...] belief; p_out: f32[]; saliency: f32[...] (shape of p) s(c) in [0, 1];
        kappa: f32[] >= 0.  kappa = 0 or s = 0 everywhere leaves the belief unchanged.
    """
    raised = p * (1.0 + kappa * saliency)
    norm = p_out + jnp.sum(raised)
    return raised / norm, p_out / norm


def to_grid(p: jax.Array, admissible_index: jax.Array, shape: tuple[int, int, int]) -> jax.Array:
    """Scatter a flat belief f32[A] onto the full grid f32[X, Y, Z] (zeros elsewhere)."""
    grid = jnp.zeros((shape[0] * shape[1] * shape[2],), p.dtype)
    return grid.at[admissible_index].set(p).reshape(shape)


def total_mass(p: jax.Array, p_out: jax.Array) -> jax.Array:
    """sum(p) + p_out (should be 1)."""
    return jnp.sum(p) + p_out


def check_belief(p: jax.Array, p_out: jax.Array, atol: float = 1e-4) -> None:
    """Raise ValueError (host side) when a concrete belief breaks the invariants."""
    import numpy as np

    p_h, po_h = np.asarray(p), float(np.asarray(p_out))
    if not (np.all(np.isfinite(p_h)) and np.isfinite(po_h)):
        raise ValueError("belief contains NaN or inf")
    if np.any(p_h < 0) or po_h < 0:
        raise ValueError(f"belief has negative mass: min p = {p_h.min()}, p_out = {po_h}")
    total = float(p_h.sum(dtype=np.float64) + po_h)
    if abs(total - 1.0) > atol:
        raise ValueError(f"belief mass sum(p) + p_out = {total}, expected 1 within {atol}")
