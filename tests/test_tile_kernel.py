"""The Pallas tile kernel (experiments/tile_kernel.py), run in Pallas's interpreter on the CPU,
against NumPy's products and against planner.score_episodes."""

import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsearch import episode, planner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from tile_kernel import gathered_tile_products, row_pieces  # noqa: E402


@given(st.integers(1, 300))
def test_row_pieces_cover_the_rows_in_powers_of_two(num_rows):
    pieces = row_pieces(num_rows)
    starts = [0] + [first + size for first, size in pieces][:-1]
    assert [first for first, _ in pieces] == starts  # consecutive from row 0
    sizes = [size for _, size in pieces]
    assert all(s >= 16 and s & (s - 1) == 0 for s in sizes)
    covered = sum(sizes)
    assert num_rows <= covered < num_rows + 16 or covered == 16  # padding under one piece


@pytest.mark.parametrize("num_r", [5, 17, 74])  # one piece; 16 + 16; 64 + 16 (the office)
@settings(max_examples=3)
@given(
    num_e=st.integers(1, 40),
    num_a=st.integers(1, 200),
    num_p=st.integers(1, 4),
    seed=st.integers(0, 2**31 - 1),
    precision=st.sampled_from(["highest", "bf16x3"]),
)
def test_kernel_equals_numpy_products(num_e, num_a, num_r, num_p, seed, precision):
    rng = np.random.default_rng(seed)
    tile, num_tiles = 8, 3
    p = rng.random((num_e, num_a), np.float32)
    blocks = rng.random((num_p, num_r, num_a), np.float32)
    rows = rng.integers(0, num_e + 2, (num_tiles, tile)).astype(np.int32)  # >= E: unused lanes
    position = rng.integers(-1, num_p, num_tiles).astype(np.int32)  # -1: an empty tile
    out = np.asarray(
        gathered_tile_products(
            p, blocks, rows, position, rows_per_program=4, chunk=32, precision=precision,
            interpret=True,
        )
    )  # fmt: skip
    assert out.shape == (num_tiles, tile, num_r)
    for t in range(num_tiles):
        if position[t] < 0:
            assert not out[t].any()
            continue
        used = rows[t] < num_e
        want = p[rows[t][used]].astype(np.float64) @ blocks[position[t]].T.astype(np.float64)
        tol = (2e-6 if precision == "highest" else 2e-5) * num_a
        np.testing.assert_allclose(out[t][used], want, rtol=0, atol=tol)


def test_kernel_gives_score_episodes_scores(coarse_room, coarse_config, params):
    config = dataclasses.replace(coarse_config, view_layout="dense")
    tables = episode.view_tables(coarse_room, config, params)
    e, tile = 12, 4
    key = jax.random.split(jax.random.key(np.random.default_rng().integers(2**31)), 3)
    p = jax.random.uniform(key[0], (e, coarse_room.num_admissible))
    position = jax.random.randint(key[1], (e,), 0, tables.num_positions)
    active = jax.random.bernoulli(key[2], 0.8, (e,))
    want = planner.score_episodes(tables, position, p, active, tile)
    rows, tile_position = planner.tile_layout(position, active, tables.num_positions, tile)
    out = gathered_tile_products(p, tables.blocks, rows, tile_position, 4, 64, interpret=True)
    width = out.shape[-1]
    got = jnp.zeros((e + 1, width)).at[rows.ravel()].set(out.reshape(-1, width))[:e]
    np.testing.assert_allclose(got[:, : tables.num_views], want.detect, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got[:, -1], want.mass, rtol=1e-5)
    assert not np.asarray(got)[~np.asarray(active)].any()  # finished episodes are not scored
