"""Per-position view geometry, tabulated once per (world, config, detection profile).

Visibility from a position does not depend on the belief, so the model's detection function b of
every view at every candidate position is computed once.  Two layouts hold it:

* :class:`ViewTables` (dense): f32[P, 2 V + P + 1, A] blocks.  Built by a traceable function, so a
  jitted run can vmap or differentiate over the detection profile and the view geometry (the
  tilts and the camera height, :class:`~jaxsearch.params.ViewGeometry`;
  ``jaxsearch.sim.run_traced``).
* :class:`SparseViewTables` (compact): only the voxels where b > 0, which are 2-7% of the
  admissible voxels for one view (office: 1880 of 44377 on average).  Built on the host from
  concrete values (``jaxsearch.sim.view_tables`` with ``ExecOptions.view_layout`` "sparse", or
  "auto" when the dense blocks would be too large).  Scoring a belief then gathers its values at
  the stored voxels instead of multiplying mostly zeros, and the tables take tens of MB instead
  of P x (2 V + P + 1) x A floats (the 10 x 8 x 2.5 m floor scene: 76 MB instead of 2.7 GB).  The
  gathers cost XLA more per element than the dense products' multiply-adds, so this saves
  memory, not time (BENCHMARKS.md).

Both expose the same reading methods (``b``, ``b_position``, ``union``) and are scored by the
functions of :mod:`jaxsearch.planner`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import belief, disk_cache, geometry, sensor
from jaxsearch.config import DetectionProfile, StaticConfig, ViewGeometry, view_angles
from jaxsearch.world import World, seen_fraction

ROW_WIDTH = 128
"""Entries per row of :class:`SparseViewTables` (each row holds voxels of one view only)."""


@dataclasses.dataclass(frozen=True)
class ViewTables:
    """Dense per-position view geometry over the admissible voxels, one block per position.

    Attributes:
        blocks: f32[P, 2 V + P + 1, A].  In block j, rows [v] hold b of view v at position j
            (zero outside the influence range Psi), rows [V + v] the indicator of Psi for that
            view, rows [2 V + k] the indicator of the union of all influence ranges at position k
            (the same in every block), and the last row ones (its product is sum(p)).
        num_positions, num_views: P and V (static).
    """

    blocks: jax.Array
    num_positions: int
    num_views: int

    def b(self, position: jax.Array, view: jax.Array) -> jax.Array:
        """Model detection function f32[A] of one view at one position."""
        return self.blocks[position, view]

    def b_position(self, position: jax.Array) -> jax.Array:
        """f32[V, A] detection function of every view at one position."""
        return self.blocks[position, : self.num_views]

    def union(self) -> jax.Array:
        """f32[P, A] indicator of the union of influence ranges at each position."""
        return self.blocks[0, 2 * self.num_views : 2 * self.num_views + self.num_positions]

    def after_miss(
        self,
        p: jax.Array,
        p_out: jax.Array,
        position: jax.Array,
        view: jax.Array,
        norm: jax.Array | None = None,
    ) -> tuple[jax.Array, jax.Array]:
        """The belief (p f32[A], p_out f32[]) after an unsuccessful look: eq. (2) (``norm``: its
        normalizer, when known; :func:`jaxsearch.belief.bayes_update`)."""
        return belief.bayes_update(p, p_out, self.b(position, view), norm)

    def miss_normalizer(
        self, p: jax.Array, p_out: jax.Array, position: jax.Array, view: jax.Array
    ) -> jax.Array:
        """Eq. (2)'s normalizer f32[] of a miss of one view, summed over the belief."""
        return belief.miss_normalizer(p, p_out, self.b(position, view))


jax.tree_util.register_dataclass(
    ViewTables, data_fields=["blocks"], meta_fields=["num_positions", "num_views"]
)


@dataclasses.dataclass(frozen=True)
class SparseViewTables:
    """Compact per-position view geometry: the voxels with b > 0, in rows of ``ROW_WIDTH``.

    At position j the stored entries are listed view by view; each view's voxels fill whole rows
    (its last row padded), so every row belongs to one view.  Padding entries hold the index A
    (a gather from a belief extended by one zero reads 0 there) and the value 0.

    Attributes:
        index: i32[P, R, W] admissible-voxel index of each entry (A for padding).
        value: f32[P, R, W] b of the entry's view at that voxel (> 0; 0 for padding).
        row_view: i32[P, R] the view each row belongs to (V for padding rows).
        view_row: i32[P, V] first row of each view.
        union_mask: f32[P, A] indicator of the union of influence ranges at each position.
        num_positions, num_views, num_admissible: P, V, A (static).
        rows_per_view: the most rows one view takes (static); R leaves that many spare rows
            after the last view, so ``rows_per_view`` rows from any view's first row are in range.
    """

    index: jax.Array
    value: jax.Array
    row_view: jax.Array
    view_row: jax.Array
    union_mask: jax.Array
    num_positions: int
    num_views: int
    num_admissible: int
    rows_per_view: int

    def view_entries(self, position: jax.Array, view: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(index i32[K, W], value f32[K, W]) of one view's entries, K = ``rows_per_view``;
        entries of other views in those rows are masked to (A, 0)."""
        k = self.rows_per_view
        start = self.view_row[position, view]
        idx = jax.lax.dynamic_slice_in_dim(self.index[position], start, k)
        val = jax.lax.dynamic_slice_in_dim(self.value[position], start, k)
        mine = (jax.lax.dynamic_slice_in_dim(self.row_view[position], start, k) == view)[:, None]
        return jnp.where(mine, idx, self.num_admissible), jnp.where(mine, val, 0.0)

    def b(self, position: jax.Array, view: jax.Array) -> jax.Array:
        """Model detection function f32[A] of one view at one position (scattered)."""
        idx, val = self.view_entries(position, view)
        dense = jnp.zeros((self.num_admissible + 1,), jnp.float32)
        return dense.at[idx.ravel()].set(val.ravel())[: self.num_admissible]

    def b_position(self, position: jax.Array) -> jax.Array:
        """f32[V, A] detection function of every view at one position (scattered)."""
        return jax.vmap(lambda v: self.b(position, v))(jnp.arange(self.num_views))

    def union(self) -> jax.Array:
        """f32[P, A] indicator of the union of influence ranges at each position."""
        return self.union_mask

    def after_miss(
        self,
        p: jax.Array,
        p_out: jax.Array,
        position: jax.Array,
        view: jax.Array,
        norm: jax.Array | None = None,
    ) -> tuple[jax.Array, jax.Array]:
        """The belief (p f32[A], p_out f32[]) after an unsuccessful look: eq. (2), touching only
        the view's stored entries before the normalization (``norm``: its normalizer, when
        known)."""
        return belief.bayes_update_entries(p, p_out, *self.view_entries(position, view), norm)

    def miss_normalizer(
        self, p: jax.Array, p_out: jax.Array, position: jax.Array, view: jax.Array
    ) -> jax.Array:
        """Eq. (2)'s normalizer f32[] of a miss of one view, summed over the belief."""
        return belief.miss_normalizer_entries(p, p_out, *self.view_entries(position, view))


jax.tree_util.register_dataclass(
    SparseViewTables,
    data_fields=["index", "value", "row_view", "view_row", "union_mask"],
    meta_fields=["num_positions", "num_views", "num_admissible", "rows_per_view"],
)


def camera_positions(world: World, view: ViewGeometry) -> jax.Array:
    """Optical centres f32[P, 3] (m) of the camera ``view.camera_height_m`` above every
    candidate position."""
    return geometry.camera_position(world.positions, view.camera_height_m)


def view_detection(
    world: World,
    config: StaticConfig,
    profile: DetectionProfile,
    angles: jax.Array,
    cam: jax.Array,
    yaw: jax.Array,
    visible: jax.Array,
    seen: jax.Array | None = None,
    edges: tuple[str, float] | None = None,
) -> tuple[jax.Array, jax.Array]:
    """(b, inside), f32[V, A] each: b for every view (pan, tilt) of ``angles`` f32[V, 2] (rad)
    at one camera f32[3] (m) parked at heading ``yaw`` (rad), with line of sight ``visible``
    bool[A] and a share ``seen`` f32[A] of each voxel's probe points seen (None: all), and the
    indicator of each view's influence range (b > 0).  ``edges`` (mode, sharpness) relaxes
    the frustum's and the range's edges of both
    (:func:`jaxsearch.sensor.detection_probability_relaxed`); None keeps them hard."""
    rise = world.admissible_centers[:, 2] - cam[2]
    fov = (config.fov_h_rad, config.fov_v_rad)

    def per_view(pt):
        axes = geometry.camera_axes(yaw, pt[0], pt[1])
        coords = geometry.camera_coordinates(world.admissible_centers, cam, axes)
        if edges is not None:
            return sensor.detection_probability_relaxed(
                coords, visible, profile, *fov, rise, seen, *edges
            )
        b = sensor.detection_probability(coords, visible, profile, *fov, rise, seen)
        return b, (b > 0.0).astype(jnp.float32)

    return jax.vmap(per_view)(angles)


def build_view_tables(
    world: World,
    config: StaticConfig,
    profile: DetectionProfile,
    view: ViewGeometry,
    edges: tuple[str, float] | None = None,
) -> ViewTables:
    """Dense tables of b, the influence ranges and their unions for all positions and views.

    Traceable in ``profile`` and ``view``.  Line of sight comes precomputed with the world
    (``World.visible``, and ``World.probes_seen`` for the hidden term: the world's, whatever
    ``view.camera_height_m``; a run checks that a concrete height is the world's); this part is
    elementwise over P x V x A.  ``edges`` (mode, sharpness), for gradients with respect to
    the view geometry, relaxes b's and the influence ranges' frustum and range edges
    (:func:`view_detection`); None keeps them hard.
    """
    cams = camera_positions(world, view)
    angles = view_angles(config, view)
    b, inside = jax.lax.map(  # P, V, A each
        lambda a: view_detection(world, config, profile, angles, *a, edges),
        (cams, world.position_yaw, world.visible, seen_fraction(world)),
    )
    union = jnp.max(inside, axis=1)  # P, A
    num_p, num_v, num_a = b.shape
    unions = jnp.broadcast_to(union, (num_p, num_p, num_a))
    ones = jnp.ones((num_p, 1, num_a), jnp.float32)
    blocks = jnp.concatenate([b, inside, unions, ones], axis=1)
    return ViewTables(blocks=blocks, num_positions=num_p, num_views=num_v)


_view_detection = jax.jit(view_detection, static_argnames=("config",))


def build_sparse_view_tables(
    world: World,
    config: StaticConfig,
    profile: DetectionProfile,
    view: ViewGeometry,
    row_width: int = ROW_WIDTH,
) -> SparseViewTables:
    """Compact tables of (world, config, a concrete ``profile`` and ``view``), built one
    position at a time on the host (peak memory V x A floats, not P x V x A).

    Holds exactly the non-zero entries of :func:`build_view_tables`'s b rows (tested).  Kept
    in the array cache when it is on (:mod:`jaxsearch.disk_cache`, keyed by the world's arrays,
    the config, the profile, the view geometry and the row width).
    """
    num_p, num_a = world.num_positions, world.num_admissible
    inputs = (
        repr(config), row_width, tuple(np.asarray(x) for x in jax.tree.leaves(world)),
        tuple(np.asarray(x) for x in jax.tree.leaves(profile)),
        tuple(np.asarray(x, np.float32) for x in jax.tree.leaves(view)),
    )  # fmt: skip
    arrays = disk_cache.cached_arrays(
        "sparse-view-tables",
        inputs,
        lambda: _sparse_arrays(world, config, profile, view, row_width),
    )
    return SparseViewTables(
        index=jnp.asarray(arrays["index"]),
        value=jnp.asarray(arrays["value"]),
        row_view=jnp.asarray(arrays["row_view"]),
        view_row=jnp.asarray(arrays["view_row"]),
        union_mask=jnp.asarray(arrays["union"]),
        num_positions=num_p,
        num_views=int(view_angles(config, view).shape[0]),
        num_admissible=num_a,
        rows_per_view=int(arrays["rows_per_view"]),
    )


def _sparse_arrays(world, config, profile, view, row_width) -> dict[str, np.ndarray]:
    """The arrays of :func:`build_sparse_view_tables` (NumPy, keyed by field name)."""
    cams = camera_positions(world, view)
    angles = view_angles(config, view)
    num_p, num_a = world.num_positions, world.num_admissible
    seen = seen_fraction(world)
    per_position = []
    for j in range(num_p):
        b = np.asarray(
            _view_detection(
                world, config, profile, angles, cams[j], world.position_yaw[j], world.visible[j],
                None if seen is None else seen[j],
            )[0]
        )  # fmt: skip
        rows_idx, rows_val, rows_view, first = [], [], [], []
        for v, bv in enumerate(b):
            nz = np.flatnonzero(bv > 0.0)
            rows = -(-nz.size // row_width)
            idx = np.full(rows * row_width, num_a, np.int32)
            val = np.zeros(rows * row_width, np.float32)
            idx[: nz.size], val[: nz.size] = nz, bv[nz]
            first.append(sum(len(r) for r in rows_view))
            rows_idx.append(idx.reshape(rows, row_width))
            rows_val.append(val.reshape(rows, row_width))
            rows_view.append(np.full(rows, v, np.int32))
        per_position.append((rows_idx, rows_val, rows_view, first, (b > 0).any(0)))
    num_v = int(angles.shape[0])
    per_view = max(1, max(len(r) for pp in per_position for r in pp[2]))
    num_rows = max(sum(len(r) for r in pp[2]) for pp in per_position) + per_view
    index = np.full((num_p, num_rows, row_width), num_a, np.int32)
    value = np.zeros((num_p, num_rows, row_width), np.float32)
    row_view = np.full((num_p, num_rows), num_v, np.int32)
    view_row = np.zeros((num_p, num_v), np.int32)
    union = np.zeros((num_p, num_a), np.float32)
    for j, (rows_idx, rows_val, rows_view, first, covered) in enumerate(per_position):
        n = sum(len(r) for r in rows_idx)
        index[j, :n] = np.concatenate(rows_idx)
        value[j, :n] = np.concatenate(rows_val)
        row_view[j, :n] = np.concatenate(rows_view)
        view_row[j] = first
        union[j] = covered
    return {
        "index": index,
        "value": value,
        "row_view": row_view,
        "view_row": view_row,
        "union": union,
        "rows_per_view": np.asarray(per_view),
    }
