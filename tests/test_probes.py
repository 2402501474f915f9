"""b's hidden term: the probe points of a target cube (``World.probes_seen``), their NumPy
reference, and searches that use them taking the reference's decisions."""

import dataclasses
import math

import jax
import numpy as np
import pytest

from jaxsearch import geometry, reference, sim
from jaxsearch.config import ConfigError, DetectionProfile, Params
from jaxsearch.params import CAMERA_HEIGHT_M
from jaxsearch.reference import ReferenceSearch
from jaxsearch.world import NUM_PROBES, restrict, seen_fraction, with_probes

HALF_M = 0.15


@pytest.fixture(scope="module")
def probed_room(coarse_room):
    return with_probes(coarse_room, HALF_M)


def test_probe_points_are_the_cube_corners_pulled_in():
    c = np.array([[1.0, 2.0, 0.5]], np.float32)
    pts = np.asarray(geometry.cube_probe_points(c, HALF_M))[0]
    assert pts.shape == (NUM_PROBES, 3)
    np.testing.assert_allclose(np.abs(pts - c), geometry.PROBE_INSET * HALF_M, rtol=1e-6)
    assert len({tuple(np.sign(p - c[0])) for p in pts}) == 8  # every corner once
    np.testing.assert_allclose(pts.mean(axis=0), c[0], atol=1e-6)


def test_probes_seen_match_the_reference(probed_room, coarse_config):
    """Every position's counts equal the NumPy reference's (its own probes and ray marching),
    0 wherever the centre is hidden; some voxels are seen in part."""
    w = probed_room
    occ, origin = np.asarray(w.occupancy), np.asarray(w.origin, np.float64)
    centres = np.asarray(w.admissible_centers, np.float64)
    got = np.asarray(w.probes_seen)
    vis = np.asarray(w.visible)
    assert got.dtype == np.uint8 and got.shape == vis.shape
    assert (got[~vis] == 0).all()
    for j, xy in enumerate(np.asarray(w.positions, np.float64)):
        cam = np.array([*xy, CAMERA_HEIGHT_M])
        want = reference.probe_share(
            occ, origin, w.voxel_size, cam, centres, vis[j], coarse_config.ray_samples, HALF_M
        )
        mismatch = np.mean(got[j] != np.rint(want * NUM_PROBES))
        assert mismatch < 1e-3, (j, mismatch)  # f32 against f64 at voxel boundaries
    part = (got > 0) & (got < NUM_PROBES)
    assert part.any() and (got == NUM_PROBES).mean() > 0.5 * vis.mean()


def test_restrict_keeps_each_kept_voxels_probes(probed_room, module_seed):
    keep = np.random.default_rng(module_seed).random(probed_room.num_admissible) < 0.3
    kept = restrict(probed_room, keep)
    np.testing.assert_array_equal(kept.probes_seen, np.asarray(probed_room.probes_seen)[:, keep])
    np.testing.assert_allclose(seen_fraction(kept), np.asarray(kept.probes_seen) / 8.0)
    assert seen_fraction(restrict(dataclasses.replace(probed_room, probes_seen=None), keep)) is None


HIDDEN = DetectionProfile(hidden_rate=2.0)


def _look_gaps(ref: ReferenceSearch) -> list[float]:
    """Record, for each look the reference takes, the relative gap between its two best view
    scores (a near tie that float32 and float64 may break differently)."""
    gaps: list[float] = []
    choose = ref.where_to_look

    def where_to_look(p, pos, pan, tilt):
        s = np.sort((ref.b[pos] @ p) / ref.look_costs(pan, tilt))[::-1]
        gaps.append(float((s[0] - s[1]) / s[0]) if s[0] > 0 else 0.0)
        return choose(p, pos, pan, tilt)

    ref.where_to_look = where_to_look
    return gaps


@pytest.mark.parametrize("seed", [3, 2024])
def test_searches_with_the_hidden_term_take_the_references_actions(
    probed_room, coarse_config, seed
):
    """With the hidden term on in model and truth, 120 seeded episodes per seed against the
    reference, which marches its own probes.  An episode may part from it only at a look whose
    two best views the reference scores within 0.2% of each other: float32 ray marching counts
    a probe on a voxel boundary differently from float64 now and then (test above), each such
    probe changes b there by exp(-2 / 8), and after tens of updates two views can tie that
    closely.  At most 3 of the 120 may part; the rest take the same views and positions."""
    params = Params(model=HIDDEN, truth=HIDDEN)
    n = 120
    key = jax.random.PRNGKey(seed)
    res = {k: np.asarray(v) for k, v in
           vars(sim.run_episodes(key, probed_room, coarse_config, params, n)).items()}  # fmt: skip
    ref = ReferenceSearch(probed_room, coarse_config, params, probe_half_m=HALF_M)
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, probed_room, coarse_config, params, n))
    parted = 0
    for i in range(n):
        gaps = _look_gaps(ref)
        out = ref.replay(draws, i)
        k = res["actions"][i]
        views, positions = res["view_log"][i][:k].tolist(), res["position_log"][i][:k].tolist()
        if out.views == views and out.positions == positions:
            assert out.found == res["found"][i]
            assert math.isclose(out.final_p_out, res["final_p_out"][i], rel_tol=1e-3)
            continue
        parted += 1
        step = next(t for t, (a, b) in enumerate(zip(out.views, views, strict=False)) if a != b)
        assert out.positions[: step + 1] == positions[: step + 1], f"episode {i} moved apart"
        assert gaps[step] < 2e-3, f"episode {i}, look {step}: gap {gaps[step]:.2e}, no tie"
    assert parted <= 3
    # the term matters here: the same draws without it take other actions somewhere
    plain = sim.run_episodes(key, probed_room, coarse_config, Params(), n)
    assert (np.asarray(plain.actions) != res["actions"]).any()


def test_the_hidden_term_needs_a_world_with_probes(coarse_room, coarse_config):
    params = Params(model=HIDDEN, truth=HIDDEN)
    with pytest.raises(ConfigError, match=r"Params.model.hidden_rate = 2.0 needs a world"):
        sim.run_episodes(jax.random.PRNGKey(0), coarse_room, coarse_config, params, 4)
    with pytest.raises(ValueError, match="probe_half_m"):
        ReferenceSearch(with_probes(coarse_room, HALF_M), coarse_config, Params())
