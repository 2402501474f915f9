import math

import numpy as np
import pytest

from jaxsearch.config import StaticConfig
from jaxsearch.scene_world import load_world, voxelize
from jaxsearch.scenes import (
    SceneError,
    builtin_mjcf_names,
    load,
    random_office,
    scene_from_spec,
    scene_from_xml,
)
from jaxsearch.scenes.mjcf import occupancy_grid, signed_distance
from jaxsearch.scenes.mjcf_write import spec_to_mjcf

PRIMITIVES = """
<mujoco>
  <asset><material name="m" rgba="0.5 0.5 0.5 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" pos="1.5 1 0"/>
    <geom name="crate" type="box" size="0.4 0.15 0.3" pos="0.8 0.7 0.3" euler="0 0 35"/>
    <geom name="ball" type="sphere" size="0.25" pos="2.2 0.6 0.9"/>
    <geom name="pipe" type="capsule" size="0.1 0.5" pos="1.6 1.5 1.0" euler="50 20 0"/>
    <geom name="egg" type="ellipsoid" size="0.3 0.15 0.2" pos="0.6 1.5 1.2" euler="10 30 60"/>
    <geom name="sheet" type="box" size="0.6 0.008 0.5" pos="2.0 1.7 0.5" euler="0 0 20"/>
    <body name="target" pos="2.5 1.2 0.4" euler="0 0 120"><geom type="box" size=".1 .1 .1"/></body>
    <site name="search_region" type="box" size="1.5 1.0 1.0" pos="1.5 1.0 1.0"/>
  </worldbody>
</mujoco>
"""


def test_load_user_mjcf_conventions():
    s = scene_from_xml(PRIMITIVES, "prims")
    assert [g.name for g in s.obstacles] == ["crate", "ball", "pipe", "egg", "sheet"]  # no floor
    assert s.region_lo == (0.0, 0.0, 0.0) and s.region_hi == (3.0, 2.0, 2.0)
    assert s.target_pos == pytest.approx((2.5, 1.2, 0.4))
    assert math.degrees(s.target_yaw) == pytest.approx(120.0)
    # without a search_region site: the bounding box of the static geoms
    s2 = scene_from_xml(
        PRIMITIVES.replace('<site name="search_region"', '<site name="other"'), "p2"
    )
    assert s2.region_lo[2] == 0.0 and s2.region_hi[0] == pytest.approx(
        2.0 + 0.6 * math.cos(math.radians(20)) + 0.008 * math.sin(math.radians(20))
    )


def test_unsupported_geom_is_a_clear_error():
    xml = PRIMITIVES.replace('type="sphere"', 'type="cylinder"').replace(
        'size="0.25"', 'size="0.25 0.3"'
    )
    with pytest.raises(
        SceneError, match=r"static geom 'ball' has type cylinder.*boxes or capsules"
    ):
        scene_from_xml(xml, "bad")
    with pytest.raises(SceneError, match="could not load"):
        scene_from_xml("<mujoco><worldbody><geom type='box'/></worldbody>", "broken")


def test_voxelization_agrees_with_analytic_geometry_away_from_boundaries(fresh_seed):
    s = scene_from_xml(PRIMITIVES, "prims")
    vs = 0.05
    occ, origin = occupancy_grid(s, vs)
    assert occ.shape == (60, 40, 40) and np.allclose(origin, 0)
    rng = np.random.default_rng(fresh_seed)
    pts = rng.uniform([0, 0, 0], [3, 2, 2], (200_000, 3))
    sd = np.min([signed_distance(g, pts) for g in s.obstacles], axis=0)
    idx = np.floor((pts - origin) / vs).astype(int)
    cell = occ[idx[:, 0], idx[:, 1], idx[:, 2]]
    inside = sd < -0.87 * vs  # the voxel centre is inside too
    outside = sd > 1.37 * vs  # farther than half an edge plus half a diagonal
    agree = np.concatenate([cell[inside], ~cell[outside]])
    assert agree.mean() >= 0.999 and inside.sum() > 1000 and outside.sum() > 100_000
    # the 16 mm sheet does not vanish in 50 mm voxels, nor at 100 mm
    for size in (0.05, 0.1):
        o, _ = occupancy_grid(s, size)
        c = np.array([2.0, 1.7, 0.5])
        k = np.floor(c / size).astype(int)
        assert o[tuple(k)] or o[k[0], k[1] + 1, k[2]] or o[k[0], k[1] - 1, k[2]]


def test_analytic_distances_hand_values():
    s = scene_from_xml(PRIMITIVES, "prims")
    ball = next(g for g in s.obstacles if g.name == "ball")
    assert signed_distance(ball, np.array([[2.2, 0.6, 1.5]]))[0] == pytest.approx(0.35)
    pipe = next(g for g in s.obstacles if g.name == "pipe")
    assert signed_distance(pipe, np.array([pipe.pos]))[0] == pytest.approx(-0.1)


def test_procedural_spec_round_trips_through_mjcf():
    spec = random_office(4, (5.0, 4.0))
    direct = occupancy_grid(scene_from_spec(spec), 0.1)[0]
    loaded = occupancy_grid(scene_from_xml(spec_to_mjcf(spec), "rt"), 0.1)[0]
    assert np.array_equal(direct, loaded)


def test_builtin_offices_are_valid_and_differ_in_size():
    """office1-3 grow in size; they and the paper-like office4-9 (tests/test_placement.py)
    hold a target resting on a surface, walls, distractors and furniture."""
    assert builtin_mjcf_names() == [f"office{i}" for i in range(1, 10)]
    cfg = StaticConfig(voxel_size_m=0.1)
    sizes = []
    for name in builtin_mjcf_names():
        scene = load(name)
        w = voxelize(scene, cfg)
        assert scene.target_pos is not None and w.num_positions >= 3
        kinds = {g.name.rstrip("0123456789") for g in scene.obstacles}
        assert {"wall", "distractor"} <= kinds and len(
            kinds & {"desk", "shelf", "cabinet", "chair", "table"}
        ) >= 2
        # the target rests on a surface and is not inside an obstacle
        c = np.array(scene.target_pos)
        assert min(signed_distance(g, c[None])[0] for g in scene.obstacles) > 0.09
        sizes.append(np.prod(w.shape))
    assert sizes[0] < sizes[1] < sizes[2]
    assert max(sizes[3:]) < sizes[1]
    assert load_world("office2", cfg).name == "office2"
    with pytest.raises(SceneError, match="no scene file"):
        load("missing.xml")


def invalid_generated_scenes(seeds: range) -> list:
    """The seeds among ``seeds`` whose generated office fails a check: target not inside
    furniture and resting on a surface, robot positions clear of obstacles (checked
    analytically, not by the voxel map), target seen from a candidate position."""
    from jaxsearch.scenes.generate import office_with_target
    from jaxsearch.scenes.validate import check_office

    cfg = StaticConfig(voxel_size_m=0.1)
    bad = []
    for seed in seeds:
        size = (float(4 + seed % 6), float(3 + (seed // 6) % 5))
        spec, target = office_with_target(seed, size, cfg)
        r = check_office(spec, target, cfg)
        if not (
            r["target_free"]
            and r["target_supported"]
            and r["positions_free"]
            and r["target_visible"]
        ):
            bad.append((seed, r))
    return bad


def test_generator_seeds_give_valid_scenes():
    """200 seeds: every one of the 30 office sizes (4-9 x 3-7 m) more than six times."""
    bad = invalid_generated_scenes(range(200))
    assert not bad, bad[:3]


@pytest.mark.slow  # about 37 s for the thousand
def test_a_thousand_generator_seeds_give_valid_scenes():
    bad = invalid_generated_scenes(range(200, 1000))
    assert not bad, bad[:3]


def test_the_validator_catches_bad_placements():
    from jaxsearch.scenes.validate import check_office

    spec = random_office(3, (6.0, 5.0))
    desk = next(b for b in spec.boxes if b.kind in ("desk", "table", "cabinet"))
    cfg = StaticConfig(voxel_size_m=0.1)
    inside = check_office(spec, (tuple(desk.center), 0.0), cfg)
    assert not inside["target_free"]
    floating = check_office(spec, ((3.0, 2.5, 1.5), 0.0), cfg)
    assert not floating["target_supported"]
    on_desk = (float(desk.center[0]), float(desk.center[1]), float(desk.hi[2] + 0.1))
    assert check_office(spec, (on_desk, 0.3), cfg)["target_supported"]
