"""The array cache (jaxsearch.disk_cache): a hit returns exactly what the computation gives, the
key covers every input, and torn entries or unwritable folders never give a wrong value."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from jaxsearch import disk_cache
from jaxsearch.config import StaticConfig, ViewGeometry
from jaxsearch.scene_world import build_world
from jaxsearch.scenes.generate import office_with_target


@pytest.fixture
def cache(tmp_path):
    disk_cache.enable(tmp_path / "cache")
    yield tmp_path / "cache"
    disk_cache.disable()


def _boom():
    raise AssertionError("computed although the entry is cached")


def test_a_cached_world_equals_one_built_without_the_cache(cache, fresh_seed):
    config = StaticConfig(voxel_size_m=0.1)
    spec, _ = office_with_target(fresh_seed % 10_000, (3.0, 3.0), config)  # a valid layout
    disk_cache.disable()
    plain = build_world(spec, config)
    disk_cache.enable(cache)
    first = build_world(spec, config)  # computes and stores
    entries = list((cache / "arrays").iterdir())
    assert [e.suffix for e in entries] == [".npz"]
    again = build_world(spec, config)  # reads the entry
    for w in (first, again):
        for name in ("visible", "admissible_index", "positions", "travel_distance_m"):
            np.testing.assert_array_equal(np.asarray(getattr(w, name)), getattr(plain, name))
    assert np.asarray(again.visible).dtype == np.bool_


def test_a_hit_does_not_compute_and_every_input_is_in_the_key(cache, fresh_seed):
    rng = np.random.default_rng(fresh_seed)
    a = rng.random((4, 5), dtype=np.float32)
    value = disk_cache.cached("f", (a, 3, 0.5), lambda: a * 2)
    np.testing.assert_array_equal(disk_cache.cached("f", (a, 3, 0.5), _boom), value)
    b = a.copy()
    b[2, 3] = np.nextafter(b[2, 3], np.float32(2))  # one ulp
    variants = [("f", (b, 3, 0.5)), ("f", (a, 4, 0.5)), ("f", (a, 3, 0.25)), ("g", (a, 3, 0.5)),
                ("f", (a.astype(np.float64), 3, 0.5)), ("f", (a.reshape(5, 4), 3, 0.5)),
                ("f", ((a, 3), 0.5))]  # fmt: skip
    keys = {disk_cache.key_of(n, i) for n, i in variants} | {disk_cache.key_of("f", (a, 3, 0.5))}
    assert len(keys) == len(variants) + 1


def test_a_torn_entry_is_computed_again_and_rewritten(cache):
    a = np.arange(6.0)
    disk_cache.cached("f", (a,), lambda: a + 1)
    (entry,) = (cache / "arrays").iterdir()
    entry.write_bytes(entry.read_bytes()[:20])  # torn
    np.testing.assert_array_equal(disk_cache.cached("f", (a,), lambda: a + 1), a + 1)
    np.testing.assert_array_equal(disk_cache.cached("f", (a,), _boom), a + 1)


def test_an_unwritable_cache_folder_still_gives_the_value(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    disk_cache.enable(blocker)  # arrays/ cannot be made under a file
    try:
        np.testing.assert_array_equal(disk_cache.cached("f", (1,), lambda: np.ones(3)), np.ones(3))
    finally:
        disk_cache.disable()


def test_the_cache_is_off_unless_enabled_and_no_cache_turns_the_cli_off(monkeypatch, tmp_path):
    assert disk_cache.enabled_folder() is None
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("JAXSEARCH_NO_CACHE", raising=False)
    assert disk_cache.cache_root() == tmp_path / "jaxsearch"
    monkeypatch.setenv("JAXSEARCH_NO_CACHE", "1")
    assert disk_cache.cache_root() is None


def test_cached_compact_view_tables_equal_the_built_ones(cache, fresh_seed):
    from jaxsearch import planner
    from jaxsearch.calibration import rendered_params

    config = StaticConfig(voxel_size_m=0.1)
    disk_cache.disable()
    spec, _ = office_with_target(fresh_seed % 10_000, (3.0, 3.0), config)
    world = build_world(spec, config)
    profile = rendered_params().model
    plain = planner.build_sparse_view_tables(world, config, profile, ViewGeometry())
    disk_cache.enable(cache)
    for _ in range(2):  # computed and stored, then read
        got = planner.build_sparse_view_tables(world, config, profile, ViewGeometry())
        for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(got), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert got.rows_per_view == plain.rows_per_view
    assert [e.suffix for e in (cache / "arrays").iterdir()] == [".npz"]
    half = dataclasses.replace(profile, b_max=0.5)  # another profile: another entry
    other = planner.build_sparse_view_tables(world, config, half, ViewGeometry())
    np.testing.assert_allclose(np.asarray(other.value).max(), 0.5, rtol=1e-6)
