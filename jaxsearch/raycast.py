"""Ray casting against MuJoCo primitives in plain JAX: the first geom each ray hits.

The renderer (:mod:`jaxsearch.render`) casts one ray per pixel.  Its scene is fixed apart from
the robot (excluded from every ray) and the target cube (a box whose pose is a per-frame
input), so the geoms are plain arrays: :class:`Primitives`, one group per MuJoCo geom type,
each group's pose in the world (MuJoCo conventions: ``size`` holds half-sizes and radii, ``rot``
is the geom frame's axes as columns, like MuJoCo's ``geom_xmat``).  :func:`cast` gives, for
rays f32[N, 3] of unit length from one origin, the distance to the first hit (m) and the index
of the hit geom in the caller's numbering, -1 and -1 where nothing is hit: what ``mjx.ray``
returns for the same geoms (the tests compare the two pixel by pixel).  Unlike ``mjx.ray`` it
needs no MJX model or data, so it traces in a fraction of the time, and a group may be padded
with inactive geoms (``active`` False) so that scenes with different geom counts share one
compiled program.

Per type, in the geom's own frame (point ``o``, direction ``v``):

* plane: the face z = 0 hit from above (v_z < 0), within ``size[:2]`` where those are > 0;
* sphere and ellipsoid: the smaller non-negative root of |(o + t v) / r|^2 = 1;
* capsule: the cylinder |(o + t v)_xy| = r with |z| <= half length, and the two end spheres;
* box: the slab method (the entry distance, or the exit one from inside the box).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

PLANE, SPHERE, CAPSULE, ELLIPSOID, BOX = 0, 2, 3, 4, 6
"""MuJoCo's geom type codes (``mjtGeom``) of the supported primitives."""
TYPES = (PLANE, SPHERE, CAPSULE, ELLIPSOID, BOX)
_TINY = 1e-12  # below this a direction component counts as zero (MuJoCo's mjMINVAL is 1e-15)


@dataclasses.dataclass(frozen=True)
class Group:
    """Geoms of one type.

    Attributes:
        kind: the MuJoCo geom type (static).
        ids: i32[G] each geom's index in the caller's numbering (MuJoCo geom ids).
        size: f32[G, 3] half-sizes / radii (m).
        pos: f32[G, 3] centres in the world (m).
        rot: f32[G, 3, 3] the geom frame's axes as columns (world <- geom).
        active: bool[G] False for padding, which no ray hits.
    """

    ids: jax.Array
    size: jax.Array
    pos: jax.Array
    rot: jax.Array
    active: jax.Array
    kind: int


jax.tree_util.register_dataclass(
    Group, data_fields=["ids", "size", "pos", "rot", "active"], meta_fields=["kind"]
)


def group(kind: int, ids, size, pos, rot, pad_to: int | None = None) -> Group:
    """A :class:`Group` from NumPy arrays, padded with inactive geoms to ``pad_to`` entries."""
    if kind not in TYPES:
        raise ValueError(f"kind = {kind}: not a supported MuJoCo geom type {TYPES}")
    n = len(ids)
    total = n if pad_to is None else pad_to
    if total < n:
        raise ValueError(f"pad_to = {pad_to} must be >= the {n} geoms")
    extra = total - n

    def padded(a, fill, dtype):
        a = np.asarray(a, dtype).reshape((n, *np.shape(fill)))
        return jnp.asarray(np.concatenate([a, np.broadcast_to(fill, (extra, *np.shape(fill)))]))

    return Group(
        ids=padded(ids, np.int32(-1), np.int32),
        size=padded(size, np.ones(3, np.float32), np.float32),
        pos=padded(pos, np.zeros(3, np.float32), np.float32),
        rot=padded(rot, np.eye(3, dtype=np.float32), np.float32),
        active=jnp.asarray(np.arange(total) < n),
        kind=kind,
    )


Primitives = tuple[Group, ...]
"""The scene's geoms, one :class:`Group` per type present (a pytree)."""


def _roots(a, b, c):
    """The two roots (t0 <= t1) of a t^2 + 2 b t + c = 0, NaN where there are none."""
    disc = b * b - a * c
    sq = jnp.sqrt(jnp.where(disc >= 0, disc, jnp.nan))
    return (-b - sq) / a, (-b + sq) / a


def _first(*ts):
    """The smallest non-negative candidate distance, inf where there is none."""
    best = jnp.full_like(ts[0], jnp.inf)
    for t in ts:
        best = jnp.minimum(best, jnp.where(t >= 0, t, jnp.inf))  # NaN compares False
    return best


def _plane(size, o, v):
    t = -o[..., 2] / jnp.where(v[..., 2] < -_TINY, v[..., 2], -1.0)
    t = jnp.where(v[..., 2] < -_TINY, t, jnp.inf)
    p = o[..., :2] + t[..., None] * v[..., :2]
    inside = jnp.all((size[..., :2] <= 0) | (jnp.abs(p) <= size[..., :2]), axis=-1)
    return jnp.where(inside & (t >= 0), t, jnp.inf)


def _ellipsoid(size, o, v):
    os, vs = o / size, v / size
    t0, t1 = _roots(jnp.sum(vs * vs, -1), jnp.sum(vs * os, -1), jnp.sum(os * os, -1) - 1.0)
    return _first(t0, t1)


def _capsule(size, o, v):
    r, half = size[..., 0], size[..., 1]
    a = jnp.sum(v[..., :2] ** 2, -1)
    b = jnp.sum(v[..., :2] * o[..., :2], -1)
    c = jnp.sum(o[..., :2] ** 2, -1) - r * r
    s0, s1 = _roots(jnp.where(a > _TINY, a, 1.0), b, c)
    side = [jnp.where((a > _TINY) & (jnp.abs(o[..., 2] + s * v[..., 2]) <= half), s, jnp.nan)
            for s in (s0, s1)]  # fmt: skip
    caps = []
    for sign in (1.0, -1.0):
        d = o - jnp.stack([0 * half, 0 * half, sign * half], -1)
        caps += _roots(jnp.sum(v * v, -1), jnp.sum(v * d, -1), jnp.sum(d * d, -1) - r * r)
    return _first(*side, *caps)


def _box(size, o, v):
    small = jnp.abs(v) < _TINY
    inv = 1.0 / jnp.where(small, _TINY, v)
    t1, t2 = (-size - o) * inv, (size - o) * inv
    # a direction parallel to a slab: inside it forever or never
    within = jnp.abs(o) <= size
    lo = jnp.where(small, jnp.where(within, -jnp.inf, jnp.inf), jnp.minimum(t1, t2))
    hi = jnp.where(small, jnp.where(within, jnp.inf, -jnp.inf), jnp.maximum(t1, t2))
    near, far = jnp.max(lo, -1), jnp.min(hi, -1)
    hit = (near <= far) & (far >= 0)
    return jnp.where(hit, jnp.where(near >= 0, near, far), jnp.inf)


_DISTANCE = {PLANE: _plane, SPHERE: _ellipsoid, ELLIPSOID: _ellipsoid, CAPSULE: _capsule, BOX: _box}
# (a sphere is an ellipsoid with equal radii: MuJoCo stores the radius in size[0] only)


def distances(g: Group, origin: jax.Array, dirs: jax.Array) -> jax.Array:
    """f32[N, G] distance (m) along each ray to each geom of the group, inf on a miss."""
    size = g.size
    if g.kind == SPHERE:
        size = jnp.broadcast_to(size[:, :1], size.shape)
    o = jnp.einsum("gji,gj->gi", g.rot, origin - g.pos, precision=jax.lax.Precision.HIGHEST)
    v = jnp.einsum("gji,nj->ngi", g.rot, dirs, precision=jax.lax.Precision.HIGHEST)
    t = _DISTANCE[g.kind](size[None], o[None], v)
    return jnp.where(g.active[None], t, jnp.inf)


def cast(prims: Primitives, origin: jax.Array, dirs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(distance f32[N] (m), geom id i32[N]) of the first hit of each unit ray ``dirs``
    f32[N, 3] from ``origin`` f32[3]; -1 and -1 where no geom is hit."""
    best = jnp.full(dirs.shape[:1], jnp.inf, jnp.float32)
    ids = jnp.full(dirs.shape[:1], -1, jnp.int32)
    for g in prims:
        t = distances(g, origin, dirs)
        k = jnp.argmin(t, axis=-1)
        tk = jnp.take_along_axis(t, k[:, None], -1)[:, 0]
        closer = tk < best
        best = jnp.where(closer, tk, best)
        ids = jnp.where(closer, g.ids[k], ids)
    hit = jnp.isfinite(best)
    return jnp.where(hit, best, -1.0), jnp.where(hit, ids, -1)
