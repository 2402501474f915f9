"""The plain-JAX ray caster against MuJoCo's own (``mjx.ray``) on every supported primitive."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxsearch import raycast
from jaxsearch.render import scene_primitives
from jaxsearch.scenes.robot import mjx_module

SHAPES = """
<mujoco>
  <asset><material name="m" rgba="0.6 0.6 0.6 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="3 2.5 0.1" pos="2 2 0" material="m"/>
    <geom name="endless" type="plane" size="0 0 1" pos="0 0 -0.5" material="m"/>
    <geom name="box" type="box" size="0.4 0.2 0.3" pos="1 1 0.5" euler="10 20 30"/>
    <geom name="ball" type="sphere" size="0.3" pos="3 1 0.8"/>
    <geom name="pill" type="capsule" size="0.15 0.4" pos="1 3 0.6" euler="70 0 20"/>
    <geom name="egg" type="ellipsoid" size="0.2 0.35 0.5" pos="3 3 0.6" euler="0 40 10"/>
    <geom name="wall" type="box" size="0.05 2 1" pos="-0.5 2 1"/>
    <geom name="ghost" type="box" size="0.3 0.3 0.3" pos="2 2 1.5" rgba="1 1 1 0"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def model():
    m = mujoco.MjModel.from_xml_string(SHAPES)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return m, d


def mjx_cast(m, d, origin, dirs):
    mjx = mjx_module()
    mm, dd = mjx.put_model(m), mjx.put_data(m, d)
    one = jax.jit(jax.vmap(lambda v: mjx.ray(mm, dd, jnp.asarray(origin), v)))
    dist, geom = one(jnp.asarray(dirs))
    return np.asarray(dist), np.asarray(geom)


def random_rays(rng, n):
    v = rng.normal(size=(n, 3))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def test_cast_matches_mjx_ray_on_every_primitive_type(model, fresh_seed):
    m, d = model
    visible = [g for g in range(m.ngeom) if m.geom(g).name != "ghost"]
    prims = scene_primitives(m, d, visible)
    assert {g.kind for g in prims} == set(raycast.TYPES)
    rng = np.random.default_rng(fresh_seed)
    cast = jax.jit(raycast.cast)
    hit_kinds = set()
    for origin in ([2.0, 2.0, 1.0], [0.2, 0.3, 1.9], [2.0, 2.0, 0.5], [1.0, 1.0, 0.5]):
        dirs = random_rays(rng, 4000)
        want_d, want_g = mjx_cast(m, d, np.float32(origin), dirs)
        got_d, got_g = cast(prims, jnp.asarray(origin, jnp.float32), jnp.asarray(dirs))
        got_d, got_g = np.asarray(got_d), np.asarray(got_g)
        same = got_g == want_g
        assert same.mean() > 0.999, (origin, same.mean())  # float32 ties at edges only
        err = np.abs(got_d[same] - want_d[same])
        assert (err <= 1e-5 * np.maximum(want_d[same], 1.0)).mean() > 0.999
        # near-tangent rays: a float32 root of the quadratics moves by up to
        # sqrt(eps_f32) * radius = 3.5e-4 * 0.5 m (the largest radius here), ours and MJX's
        # each, so they may differ by twice that (seed 386472028 gave 3.0e-4)
        assert err.max() <= 2 * np.sqrt(np.finfo(np.float32).eps) * 0.5, err.max()
        hit_kinds |= {int(m.geom_type[g]) for g in got_g[got_g >= 0]}
    assert hit_kinds == set(raycast.TYPES)  # every type was hit somewhere


def test_hand_values_and_inside_a_box(model):
    m, d = model
    prims = scene_primitives(m, d, [m.geom("wall").id, m.geom("ball").id])
    # straight at the ball's centre from 2 m: hits its surface at 2 - 0.3
    dist, geom = raycast.cast(prims, jnp.array([1.0, 1.0, 0.8]), jnp.array([[1.0, 0.0, 0.0]]))
    assert math.isclose(float(dist[0]), 1.7, abs_tol=1e-6) and int(geom[0]) == m.geom("ball").id
    # from inside the wall the ray leaves through its far face (as mjx.ray does)
    dist, geom = raycast.cast(prims, jnp.array([-0.5, 2.0, 1.0]), jnp.array([[1.0, 0.0, 0.0]]))
    assert math.isclose(float(dist[0]), 0.05, abs_tol=1e-6) and int(geom[0]) == m.geom("wall").id
    # nothing there
    dist, geom = raycast.cast(prims, jnp.array([1.0, 1.0, 0.8]), jnp.array([[0.0, 0.0, 1.0]]))
    assert float(dist[0]) == -1.0 and int(geom[0]) == -1


def test_padding_is_never_hit_and_keeps_one_compiled_program(model, fresh_seed):
    m, d = model
    ids = [m.geom("box").id, m.geom("wall").id]
    g = m.geom_type[ids[0]]
    rng = np.random.default_rng(fresh_seed)
    dirs = jnp.asarray(random_rays(rng, 500))
    origin = jnp.array([2.0, 2.0, 1.0])
    kw = dict(size=m.geom_size[ids], pos=d.geom_xpos[ids], rot=d.geom_xmat[ids].reshape(-1, 3, 3))
    plain = (raycast.group(int(g), ids, **kw),)
    padded = (raycast.group(int(g), ids, **kw, pad_to=8),)
    want = raycast.cast(plain, origin, dirs)
    cast = jax.jit(lambda p, o, v: raycast.cast(p, o, v))  # its own cache (not the module's)
    got = cast(padded, origin, dirs)
    np.testing.assert_array_equal(np.asarray(got[1]), np.asarray(want[1]))
    np.testing.assert_allclose(np.asarray(got[0]), np.asarray(want[0]), rtol=1e-6)  # 1 ulp: fusion
    # a scene of one geom padded to the same count runs the same program
    one = (raycast.group(int(g), ids[:1], **{k: v[:1] for k, v in kw.items()}, pad_to=8),)
    cast(one, origin, dirs)
    assert cast._cache_size() == 1


def test_bad_groups_are_refused():
    with pytest.raises(ValueError, match="kind = 5"):
        raycast.group(5, [0], np.ones((1, 3)), np.zeros((1, 3)), np.eye(3)[None])
    with pytest.raises(ValueError, match="pad_to = 1"):
        raycast.group(6, [0, 1], np.ones((2, 3)), np.zeros((2, 3)), np.eye(3)[None] * [[1]] * 2,
                      pad_to=1)  # fmt: skip
