"""The belief: p(c_i) over the voxels that may hold the target, plus p_out.

The planner keeps the belief as a flat vector over the scene's target-admissible voxels
(``World.admissible_index``); every other voxel (obstacles, free air far from any surface) holds no
probability, so storing it would only cost bandwidth.  :func:`to_grid` scatters it back to the full
grid for display.  ``bayes_update`` works on any shape.

Invariant: p >= 0, p_out >= 0, sum(p) + p_out = 1.

Called eagerly on concrete arrays, the updates check their arguments on the host (shapes,
ranges, a normalizer above zero) and raise :class:`~jaxsearch.errors.ConfigError` naming the
argument; under ``jit`` (the search loop) they check nothing and cost nothing extra.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch.errors import ConfigError


def _concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _check_values(fn: str, name: str, x, lo: float, hi: float | None = None) -> None:
    """ConfigError unless every value of concrete ``x`` is finite and in [lo, hi]."""
    a = np.asarray(x, np.float64)
    top = np.inf if hi is None else hi
    if a.size and (not np.all(np.isfinite(a)) or a.min() < lo or a.max() > top):
        span = f"[{np.nanmin(a):.4g}, {np.nanmax(a):.4g}]" if np.any(np.isfinite(a)) else "NaN"
        allowed = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ConfigError(f"{fn}: {name} spans {span}; allowed finite values in {allowed}")


def _check_update(fn: str, p, p_out, other, other_name: str, hi: float | None) -> None:
    """The host-side checks of an eager update (see the module docstring)."""
    if np.shape(other) != np.shape(p):
        raise ConfigError(
            f"{fn}: {other_name} has shape {np.shape(other)}, p {np.shape(p)}; they must match"
        )
    if np.ndim(p_out) != 0:
        raise ConfigError(f"{fn}: p_out must be a scalar, got shape {np.shape(p_out)}")
    _check_values(fn, "p", p, 0.0)
    _check_values(fn, "p_out", p_out, 0.0, 1.0)
    _check_values(fn, other_name, other, 0.0, hi)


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
    eager = _concrete(p, p_out, b, norm)
    if eager:
        _check_update("bayes_update", p, p_out, b, "b", 1.0)
    miss = p * (1.0 - b)
    norm = miss_normalizer(p, p_out, b) if norm is None else norm
    if eager and not float(norm) > 0.0:
        raise ConfigError(
            "bayes_update: the look leaves no mass (p_out + sum p (1 - b) = 0: b = 1 wherever "
            "p > 0 and p_out = 0), so eq. (2) is 0 / 0"
        )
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
    if _concrete(p, p_out, saliency, kappa):
        _check_update("saliency_update", p, p_out, saliency, "saliency", 1.0)
        _check_values("saliency_update", "kappa", kappa, 0.0)
    raised = p * (1.0 + kappa * saliency)
    norm = p_out + jnp.sum(raised)
    return raised / norm, p_out / norm


def saliency_update_bounded(
    p: jax.Array, p_out: jax.Array, saliency: jax.Array, seen: jax.Array, kappa: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Attention's update without compounding (``StaticConfig.saliency_rule`` "max"): each
    voxel's evidence is the largest saliency any frame has given it, and a frame applies only
    what it adds, as the likelihood ratio

        r_i = (1 + kappa max(seen_i, s_i)) / (1 + kappa seen_i),
        p'(c_i) = p(c_i) r_i / (p_out + sum_j p(c_j) r_j),   p'_out = p_out / (same),
        seen'_i = max(seen_i, s_i).

    Over a search a voxel is raised by 1 + kappa max_t s_t(c) in all, at most 1 + kappa: a
    fully salient voxel seen once gains what :func:`saliency_update` gives it, and seeing the
    same spot again raises it no further (the unbounded rule multiplies by 1 + kappa s on every
    frame).

    Args:
        p: f32[...] belief; p_out: f32[]; saliency: f32[...] (shape of p) s(c) in [0, 1] of
        this frame; seen: f32[...] (shape of p) in [0, 1], the evidence applied so far (zeros
        at the start of a search); kappa: f32[] >= 0.
    Returns:
        (p', p'_out, seen').
    """
    if _concrete(p, p_out, saliency, seen, kappa):
        _check_update("saliency_update_bounded", p, p_out, saliency, "saliency", 1.0)
        _check_update("saliency_update_bounded", p, p_out, seen, "seen", 1.0)
        _check_values("saliency_update_bounded", "kappa", kappa, 0.0)
    new_seen = jnp.maximum(seen, saliency)
    raised = p * ((1.0 + kappa * new_seen) / (1.0 + kappa * seen))
    norm = p_out + jnp.sum(raised)
    return raised / norm, p_out / norm, new_seen


def admit_from_outside(
    p: jax.Array, p_out: jax.Array, joining: jax.Array, outside_count: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Voxels that join the search region take their prior mass from p_out (unknown-boundary
    search, issue 25): p_out is the belief that the target lies in one of ``outside_count``
    voxels outside the region, spread evenly over them (the prior is uniform and no look has
    seen them), so each joining voxel takes exactly its share p_out / outside_count and p_out
    keeps the rest.  Mass is conserved: sum p' + p'_out = sum p + p_out.

    Args:
        p: f32[A] the belief, 0 at every voxel outside the region.
        p_out: f32[] the mass outside the region.
        joining: bool[A] the voxels entering the region now (each outside it before).
        outside_count: f32[] or i32[] how many voxels could hold the target outside the region
            before this step (the caller's count; at least ``joining.sum()``).
    Returns:
        (p', p'_out).
    """
    n_join = jnp.sum(jnp.asarray(joining, jnp.float32))
    count = jnp.asarray(outside_count, jnp.float32)
    if _concrete(p, p_out, joining, outside_count):
        if np.shape(joining) != np.shape(p):
            raise ConfigError(
                f"admit_from_outside: joining has shape {np.shape(joining)}, p {np.shape(p)}; "
                "they must match"
            )
        _check_values("admit_from_outside", "p_out", p_out, 0.0, 1.0)
        if float(count) < float(n_join):
            raise ConfigError(
                f"admit_from_outside: outside_count = {float(count):g} is below the "
                f"{int(n_join)} joining voxels; allowed >= the number joining"
            )
        if np.any(np.asarray(p)[np.asarray(joining, bool)] != 0):
            raise ConfigError("admit_from_outside: a joining voxel already holds mass (p > 0)")
    share = jnp.where(count > 0, p_out / jnp.maximum(count, 1.0), 0.0)
    p_new = jnp.where(joining, share, p)
    return p_new, p_out - share * n_join


def to_grid(p: jax.Array, admissible_index: jax.Array, shape: tuple[int, int, int]) -> jax.Array:
    """Scatter a flat belief f32[A] onto the full grid f32[X, Y, Z] (zeros elsewhere)."""
    grid = jnp.zeros((shape[0] * shape[1] * shape[2],), p.dtype)
    return grid.at[admissible_index].set(p).reshape(shape)


def total_mass(p: jax.Array, p_out: jax.Array) -> jax.Array:
    """sum(p) + p_out (should be 1)."""
    return jnp.sum(p) + p_out


def check_belief(p: jax.Array, p_out: jax.Array, atol: float = 1e-4) -> None:
    """Raise ValueError (host side) when a concrete belief breaks the invariants."""
    p_h, po_h = np.asarray(p), float(np.asarray(p_out))
    if not (np.all(np.isfinite(p_h)) and np.isfinite(po_h)):
        raise ValueError("belief contains NaN or inf")
    if np.any(p_h < 0) or po_h < 0:
        raise ValueError(f"belief has negative mass: min p = {p_h.min()}, p_out = {po_h}")
    total = float(p_h.sum(dtype=np.float64) + po_h)
    if abs(total - 1.0) > atol:
        raise ValueError(f"belief mass sum(p) + p_out = {total}, expected 1 within {atol}")
