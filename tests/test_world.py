import numpy as np
import pytest

from jaxsearch.config import StaticConfig
from jaxsearch.errors import SceneError
from jaxsearch.grids import admissible_mask
from jaxsearch.scene_world import build_world, load_world
from jaxsearch.scenes import scene_from_spec
from jaxsearch.scenes.mjcf import occupancy_grid
from jaxsearch.scenes.procedural import Box, SceneSpec, builtin_scene, random_office


def _grid(boxes, n=10, vs=0.1):
    spec = SceneSpec("t", (n * vs,) * 3, tuple(boxes))
    return occupancy_grid(scene_from_spec(spec), vs)[0]


def test_voxelize_keeps_thin_walls_and_is_exact_for_grid_aligned_boxes():
    thin = Box((0.52, 0.5, 0.5), (0.01, 0.5, 0.5), "wall")  # 2 cm thick, inside voxel column 5
    occ = _grid((thin,))
    assert occ[:, 5, 5].tolist() == [False] * 5 + [True] + [False] * 4 and occ.sum() == 100
    thick = Box((0.5, 0.5, 0.35), (0.2, 0.3, 0.35), "desk")  # x [0.3,0.7), y [0.2,0.8), z [0,0.7)
    occ = _grid((thick,))
    centers = (np.arange(10) + 0.5) * 0.1
    want = (
        ((centers >= 0.3) & (centers < 0.7))[:, None, None]
        & ((centers >= 0.2) & (centers < 0.8))[None, :, None]
        & (centers < 0.7)[None, None, :]
    )
    assert np.array_equal(occ, want)
    # a face inside a voxel marks it when it reaches the voxel's inscribed ball
    off = Box((0.5, 0.5, 0.5), (0.21, 0.3, 0.3), "desk")  # x face at 0.71: centre 0.75 is 0.04 away
    assert _grid((off,))[7, 5, 5] and not _grid((off,))[8, 5, 5]


def test_admissible_voxels_rest_on_surfaces():
    cfg = StaticConfig(voxel_size_m=0.1, support_band_m=0.2, target_height_band_m=(0.0, 2.0))
    occ = np.zeros((3, 3, 12), bool)
    occ[1, 1, :7] = True  # a pillar 0.7 m tall
    adm = admissible_mask(occ, 0.1, cfg)
    assert adm[0, 0].tolist() == [True, True] + [False] * 10  # floor band: centres 0.05, 0.15
    assert adm[1, 1].tolist() == [False] * 7 + [True, True] + [False] * 3  # on the pillar top
    cfg2 = StaticConfig(voxel_size_m=0.1, support_band_m=0.2, target_height_band_m=(0.5, 2.0))
    assert not admissible_mask(occ, 0.1, cfg2)[0, 0].any()


def test_generator_is_seeded():
    a, b, c = random_office(5), random_office(5), random_office(6)
    assert a == b and a != c


@pytest.mark.parametrize("seed", range(0, 40, 3))
def test_random_offices_give_valid_worlds(seed):
    cfg = StaticConfig(voxel_size_m=0.1)
    w = build_world(random_office(seed, (float(4 + seed % 5), float(3 + seed % 4))), cfg)
    occ = np.asarray(w.occupancy)
    assert w.num_admissible > 100 and w.num_positions >= 2
    # positions are on free, inflated floor and mutually reachable
    cells = np.floor(np.asarray(w.positions) / 0.1).astype(int)
    assert np.asarray(w.floor_free)[cells[:, 0], cells[:, 1]].all()
    assert not occ[cells[:, 0], cells[:, 1], : int(1.0 / 0.1)].any()
    t = np.asarray(w.travel_distance_m)
    assert np.isfinite(t).all() and np.allclose(np.diag(t), 0)
    # travel is at least the straight-line distance
    straight = np.linalg.norm(
        np.asarray(w.positions)[:, None] - np.asarray(w.positions)[None], axis=-1
    )
    assert np.all(t >= straight - 1e-4)
    # admissible voxels are free
    adm = np.unravel_index(np.asarray(w.admissible_index), w.shape)
    assert not occ[adm].any()


def test_builtin_names_and_errors():
    assert builtin_scene("office").size == (6.0, 5.0, 2.0)
    assert builtin_scene("random:3:5x4").size == (5.0, 4.0, 2.0)
    with pytest.raises(ValueError, match="unknown scene 'nope'"):
        builtin_scene("nope")
    with pytest.raises(ValueError, match="random:SEED"):
        builtin_scene("random:x")
    with pytest.raises(SceneError, match="no free floor"):
        load_world("room", StaticConfig(voxel_size_m=0.1, robot_radius_m=3.0))
