"""Traced programs kept on disk (jaxsearch.program_cache): a loaded program computes what the
traced function does, every static input and shape is in the key, and torn entries are
traced again."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import disk_cache, program_cache


@pytest.fixture
def cache(tmp_path):
    disk_cache.enable(tmp_path)
    program_cache._LOADED.clear()
    yield tmp_path / "programs"
    disk_cache.disable()
    program_cache._LOADED.clear()


def _fn(scale):
    @jax.jit
    def fn(tree, n):
        x, (y,) = tree["x"], tree["y"]
        return {"a": jnp.cumsum(x * scale + y), "b": (n * 2, jnp.sin(x).sum())}

    return fn


def _args(rng, size=7):
    x = jnp.asarray(rng.normal(size=size), jnp.float32)
    return ({"x": x, "y": (jnp.float32(rng.normal()),)}, jnp.int32(rng.integers(100)))


def _no_export(*_a, **_k):
    raise AssertionError("traced again although the program is on disk")


def test_a_loaded_program_computes_what_the_traced_function_does(cache, fresh_seed, monkeypatch):
    rng = np.random.default_rng(fresh_seed)
    args = _args(rng)
    want = jax.tree.leaves(_fn(1.5)(*args))
    got = program_cache.call("f", ("scale", 1.5), _fn(1.5), args)
    assert len(list(cache.iterdir())) == 1
    program_cache._LOADED.clear()  # as in a new process
    monkeypatch.setattr(jax.export, "export", _no_export)
    again = program_cache.call("f", ("scale", 1.5), _fn(1.5), args)
    program_cache.call("f", ("scale", 1.5), _fn(1.5), _args(rng))  # new values, same shapes
    (program,) = program_cache._LOADED.values()
    assert program._cache_size() == 1  # loaded once, then served without tracing again
    for w, g, a in zip(want, got, again, strict=True):
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
        np.testing.assert_array_equal(np.asarray(a), np.asarray(w))


def test_statics_shapes_and_names_are_in_the_key(cache, fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    args = _args(rng)
    program_cache.call("f", ("scale", 1.5), _fn(1.5), args)
    out = program_cache.call("f", ("scale", 2.5), _fn(2.5), args)  # another closure constant
    np.testing.assert_array_equal(np.asarray(out[0]), np.asarray(_fn(2.5)(*args)["a"]))
    program_cache.call("f", ("scale", 1.5), _fn(1.5), _args(rng, size=8))  # another shape
    program_cache.call("g", ("scale", 1.5), _fn(1.5), args)  # another name
    assert len(list(cache.iterdir())) == 4


def test_a_torn_entry_is_traced_again(cache, fresh_seed):
    args = _args(np.random.default_rng(fresh_seed))
    want = program_cache.call("f", (), _fn(1.0), args)
    (entry,) = cache.iterdir()
    entry.write_bytes(entry.read_bytes()[:100])
    program_cache._LOADED.clear()
    got = program_cache.call("f", (), _fn(1.0), args)
    np.testing.assert_array_equal(np.asarray(got[0]), np.asarray(want[0]))
    assert entry.stat().st_size > 100  # rewritten whole


def test_with_the_cache_off_nothing_is_written(tmp_path, fresh_seed):
    assert disk_cache.enabled_folder() is None
    args = _args(np.random.default_rng(fresh_seed))
    loaded = len(program_cache._LOADED)
    out = program_cache.call("f", (), _fn(1.0), args)
    np.testing.assert_array_equal(np.asarray(out[0]), np.asarray(_fn(1.0)(*args)["a"]))
    assert len(program_cache._LOADED) == loaded and not list(tmp_path.iterdir())


def test_a_program_that_cannot_be_exported_runs_as_traced(cache, fresh_seed, monkeypatch):
    tries = []

    def refuse(*_a, **_k):
        tries.append(1)
        raise ValueError("custom call without compatibility guarantees")

    monkeypatch.setattr(jax.export, "export", refuse)
    args = _args(np.random.default_rng(fresh_seed))
    for _ in range(2):  # the refusal is remembered: no second try
        out = program_cache.call("f", ("refused",), _fn(1.0), args)
        np.testing.assert_array_equal(np.asarray(out[0]), np.asarray(_fn(1.0)(*args)["a"]))
    assert not cache.exists() and len(tries) == 1
