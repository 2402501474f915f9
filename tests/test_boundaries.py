"""Search with unknown boundaries (jaxsearch.boundaries): the map, the region, the primary scan
and the moves over the known floor, against the NumPy oracle (jaxsearch.reference.boundaries)
and their invariants, step by step."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsearch import boundaries, geometry, map_frontier, sim
from jaxsearch.config import (
    ConfigError,
    ExecOptions,
    Params,
    StaticConfig,
    ViewGeometry,
    check_compatible,
    num_views,
)
from jaxsearch.policies import GREEDY, Frontier
from jaxsearch.reference import boundaries as ref_b
from jaxsearch.reference.search import camera_axes
from jaxsearch.scene_world import load_world
from jaxsearch.world import build_world_from_grid

UNKNOWN_CONFIG = StaticConfig(voxel_size_m=0.1, max_actions=30, boundaries="unknown")


@pytest.fixture(scope="module")
def mapped_room():
    return boundaries.with_map(load_world("room", UNKNOWN_CONFIG), UNKNOWN_CONFIG)


@pytest.fixture(scope="module")
def oracle_room(mapped_room):
    return ref_b.ReferenceUnknownSearch(mapped_room, UNKNOWN_CONFIG, Params())


def _frustum_margin(ref, pos, view):
    """f64[N]: each voxel centre's distance (m, signed: inside > 0) from the nearest side
    plane of a look's frustum, by the reference's geometry."""
    pan, tilt = ref.angles[view]
    cfg = ref.config
    x, y, z = ((ref.all_centres - ref.cams[pos]) @ camera_axes(ref.yaw[pos], pan, tilt).T).T
    return np.minimum.reduce(
        [
            z * math.sin(cfg.fov_h_rad / 2) - np.abs(x) * math.cos(cfg.fov_h_rad / 2),
            z * math.sin(cfg.fov_v_rad / 2) - np.abs(y) * math.cos(cfg.fov_v_rad / 2),
        ]
    )


def test_map_tables_and_looks_match_the_reference(mapped_room, oracle_room, fresh_seed):
    """Lines of sight to every voxel and the primary scans equal the oracle's; each look maps
    the oracle's voxels but for centres within 1e-5 m of a frustum plane (float32 against
    float64; centres exactly on a plane, a whole plane of them where a side plane runs along
    a grid axis, are seen by both: jaxsearch.geometry.FRUSTUM_SLACK)."""
    ref, tab = oracle_room, mapped_room.mapping
    for j in range(mapped_room.num_positions):
        np.testing.assert_array_equal(np.asarray(tab.sees[j]), ref.sees[j])
        views = np.asarray(tab.scan_views[j])
        assert views[: len(ref.scan[j])].tolist() == ref.scan[j]
        assert (views[len(ref.scan[j]) :] == -1).all()
    rng = np.random.default_rng(fresh_seed)
    for _ in range(6):
        j = int(rng.integers(mapped_room.num_positions))
        v = int(rng.integers(num_views(UNKNOWN_CONFIG, Params())))
        got = np.asarray(boundaries.look_seen(mapped_room, UNKNOWN_CONFIG, tab.sees[j], j, v))
        want = ref.seen_by(j, v)
        differ = got != want
        assert np.all(np.abs(_frustum_margin(ref, j, v)[differ]) < 1e-5), (j, v)
        assert want.sum() > 0
    assert int(tab.free_voxels) == ref.free_voxels


def test_known_floor_and_travel_match_the_reference(mapped_room, oracle_room, fresh_seed):
    """On random partial maps: the floor the robot knows and the shortest paths over it."""
    rng = np.random.default_rng(fresh_seed)
    truth = np.asarray(mapped_room.occupancy).reshape(-1)
    ref = oracle_room
    for share in (0.6, 0.9, 0.99):
        known = np.where(rng.random(truth.size) < share, np.where(truth, 2, 1), 0)
        known = known.astype(np.uint8)
        for j in range(mapped_room.num_positions):
            got = np.asarray(boundaries.known_travel(jnp.asarray(known), mapped_room, j))
            want = ref.travel_from(known, j)
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    floor = np.asarray(boundaries.known_floor(jnp.asarray(known), mapped_room))
    grid = known.reshape(ref.shape)
    blocked = (grid[:, :, 0:10] != 1).any(axis=2)  # the floor to robot_height_m (1 m)
    np.testing.assert_array_equal(floor, ~ref_b.inflate(blocked, 0.35 / 0.1 + 0.5))


def test_a_fully_known_map_gives_the_true_floor_and_travel(mapped_room):
    truth = jnp.where(mapped_room.occupancy.reshape(-1), 2, 1).astype(jnp.uint8)
    floor = boundaries.known_floor(truth, mapped_room)
    np.testing.assert_array_equal(np.asarray(floor), np.asarray(mapped_room.floor_free))
    for j in range(mapped_room.num_positions):
        got = boundaries.known_travel(truth, mapped_room, j)
        np.testing.assert_allclose(got, mapped_room.travel_distance_m[j], rtol=1e-6)


def test_admission_takes_each_voxels_prior_share(mapped_room, fresh_seed):
    """A voxel joining the region takes p_out / (n_out + p0 A / (1 - p0)); from the empty
    region every voxel takes the uniform prior's (1 - p0) / A; mass is conserved."""
    rng = np.random.default_rng(fresh_seed)
    w = mapped_room
    n, num_a = int(np.prod(w.shape)), w.num_admissible
    adm = np.asarray(w.admissible_index)
    p0 = float(rng.uniform(0.01, 0.3))
    prm = Params(p_out=p0)
    empty = np.zeros(n, bool)
    first = empty.copy()
    first[adm[rng.random(num_a) < 0.3]] = True
    p, p_out = boundaries.admitted(jnp.zeros(num_a), jnp.float32(1.0), empty, first, w, prm)
    p = np.asarray(p)
    np.testing.assert_allclose(p[first[adm]], (1 - p0) / num_a, rtol=1e-5)
    assert (p[~first[adm]] == 0).all()
    np.testing.assert_allclose(p.sum() + float(p_out), 1.0, rtol=1e-6)
    # later, after some updates: scale the belief as a miss would, then grow again
    p = p * rng.uniform(0.2, 1.0, num_a)
    p_out = float(p_out)
    total = p.sum() + p_out
    p, p_out = p / total, p_out / total
    second = first | (rng.random(n) < 0.3)
    n_out = num_a - first[adm].sum()
    share = p_out / (n_out + p0 * num_a / (1 - p0))
    q, q_out = boundaries.admitted(jnp.asarray(p), jnp.float32(p_out), first, second, w, prm)
    joined = second[adm] & ~first[adm]
    np.testing.assert_allclose(np.asarray(q)[joined], share, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(q)[~joined], p[~joined], rtol=1e-6)
    np.testing.assert_allclose(float(q_out), p_out - share * joined.sum(), rtol=1e-4)


def _compare(world, config, params, key, n, max_parted, policy=GREEDY, oracle=None):
    """The episodes of ``policy`` against its oracle's (default greedy's), episode by episode;
    returns the JAX run's results."""
    run = sim.run_episodes(key, world, config, params, n, policy=policy)
    res = {k: np.asarray(v) for k, v in vars(run).items()}
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, world, config, params, n))
    ref = (oracle or ref_b.ReferenceUnknownSearch)(world, config, params)
    parted, moved, scanned = 0, 0, 0
    for i in range(n):
        out = ref.replay(draws, i)
        k = res["actions"][i]
        same = (
            out.views == res["view_log"][i][:k].tolist()
            and out.positions == res["position_log"][i][:k].tolist()
            and out.found == res["found"][i]
            and out.moves == res["moves"][i]
            and out.scan_looks == res["primary_scan_looks"][i]
        )
        if not same:
            parted += 1
            continue
        assert math.isclose(out.time_s, res["time_s"][i], rel_tol=1e-4), i
        assert math.isclose(out.distance_m, res["distance_m"][i], rel_tol=1e-4, abs_tol=1e-4)
        assert math.isclose(out.final_p_out, res["final_p_out"][i], rel_tol=1e-3), i
        assert abs(out.region_voxels - res["region_voxels_final"][i]) <= 0.005 * out.region_voxels
        assert abs(out.map_known_fraction - res["map_known_fraction_final"][i]) <= 0.005
        moved += out.moves > 0
        scanned += out.scan_looks == config.primary_scan_looks
    assert parted <= max_parted, f"{parted} of {n} episodes took other decisions"
    assert 0 < moved < n and scanned > 0
    return res


@pytest.mark.parametrize("scene", [pytest.param("room", marks=pytest.mark.slow), "door"])
def test_episodes_take_the_references_decisions(scene, mapped_room, fresh_seed):
    """100 episodes in each of two scenes (the built-in room, and two rooms joined by a door):
    the same scan, views, positions and outcomes as the oracle, and the same region and map to
    within 0.5% (float32 against float64; at most 1 of 100 may part from the oracle, where a
    look's centre lies within float32's reach of a frustum plane or a ray's sample on a voxel
    face)."""
    cfg = UNKNOWN_CONFIG.replace(max_actions=24)  # the world's tables do not depend on it
    world = mapped_room if scene == "room" else boundaries.with_map(_door_world(cfg), cfg)
    _compare(world, cfg, Params(), jax.random.PRNGKey(fresh_seed), 100, 1)


@pytest.mark.slow
def test_office_episodes_take_the_references_decisions(fresh_seed):
    """The same in the built-in 6 x 5 m office (14 positions, about 4 min on the 2-core VM)."""
    world = boundaries.with_map(load_world("office", UNKNOWN_CONFIG), UNKNOWN_CONFIG)
    _compare(world, UNKNOWN_CONFIG, Params(), jax.random.PRNGKey(fresh_seed), 200, 2)


def test_frontier_episodes_take_the_references_decisions(fresh_seed):
    """The frontier policy in the two-room world, 100 episodes: the oracle's scan, views,
    positions and outcomes (at most 1 of 100 may part, as greedy's; the oracle's moves are the
    frontier rule's, so a policy that moved as greedy would part from it)."""
    cfg = UNKNOWN_CONFIG.replace(max_actions=24)
    world = boundaries.with_map(_door_world(cfg), cfg)
    key = jax.random.PRNGKey(fresh_seed)
    _compare(world, cfg, Params(), key, 100, 1, Frontier(), ref_b.ReferenceFrontier)


def test_the_frontier_and_its_shares_match_the_reference(mapped_room, fresh_seed):
    """frontier and frontier_shares on a random map and random competing positions against
    the oracle's dilation, spheres and nearest cameras (up to voxels within float32's reach of
    a sphere or of the tie tolerance); a policy that needs unknown boundaries
    refuses known ones, by name."""
    rng = np.random.default_rng(fresh_seed)
    cfg, w = UNKNOWN_CONFIG, mapped_room
    ref = ref_b.ReferenceFrontier(w, cfg, Params(viewing_radius_m=2.0), lines_of_sight=False)
    known = rng.choice(3, len(ref.occ_flat), p=[0.5, 0.3, 0.2]).astype(np.uint8)
    edge = ref.frontier(known)
    np.testing.assert_array_equal(np.asarray(map_frontier.frontier(jnp.asarray(known), w)), edge)
    assert 0 < edge.sum() < (known == 0).sum()
    competing = rng.random(w.num_positions) < 0.6
    competing[:2] = True
    got = map_frontier.frontier_shares(jnp.asarray(known), competing, w, ref.params)
    want = ref.shares(known, competing)
    d2 = np.sum((ref.all_centres[None] - ref.cams[:, None]) ** 2, axis=-1)[competing]
    gap = np.diff(np.sort(d2, axis=0)[:2], axis=0)[0]  # nearest to second (m^2)
    close = (np.abs(d2 - 4.0) < 1e-4).any(axis=0) | (np.abs(gap - map_frontier.TIE_M2) < 1e-4)
    assert np.abs(np.asarray(got) - want).sum() <= 2 * (close & edge).sum()
    assert (want[~competing] == 0).all() and want.sum() > 0
    known_cfg = cfg.replace(boundaries="known")
    with pytest.raises(ConfigError, match="policy 'frontier' needs StaticConfig.boundaries"):
        sim.check_run(load_world("room", known_cfg), known_cfg, Params(), policy=Frontier())


def _steps(world, config, params, draws):
    """The batch's states after each decision, from the start (NumPy)."""
    tables = sim.view_tables(world, config, params)
    iterate = jax.jit(sim.iteration(world, tables, config, params, sim.DEFAULT_OPTIONS, GREEDY))
    state = jax.vmap(lambda d: sim.reset_from_draws(d, world, config, params))(draws)
    out = [jax.tree.map(np.asarray, state)]
    while not bool(np.all(out[-1].done)):
        state = iterate(state, draws)
        out.append(jax.tree.map(np.asarray, state))
    return out


def _door_world(config):
    """Two rooms of 2 x 3.2 m (0.1 m voxels, 1.5 m high) split by a wall at x = 2.0-2.1 m
    with a 0.9 m door at y = 2.2-3.1 m; positions on a 1 m lattice from (0.55, 0.55) m."""
    occ = np.zeros((41, 33, 15), bool)
    occ[0], occ[-1], occ[:, 0], occ[:, -1] = True, True, True, True
    occ[20, :, :] = True
    occ[20, 22:31, :13] = False  # the door
    return build_world_from_grid(occ, np.zeros(3), 0.1, config, "door")


def test_the_region_grows_only_through_known_free_space(fresh_seed):
    """Step by step in the two-room world: the map and the region only grow; the region is
    exactly the known free voxels inside the visited viewing spheres that known free voxels
    connect to a visited camera (the oracle's connected components); nothing of room B joins
    before a door voxel is known free, though the near field of a position beside the wall
    knows free voxels behind it (at the start, before any look: the first look may see the
    door); p is 0 outside the region and sum p + p_out = 1; every move
    goes to a position the known floor reaches, by its shortest path over the known floor."""
    cfg = UNKNOWN_CONFIG.replace(max_actions=24)
    world = boundaries.with_map(_door_world(cfg), cfg)
    prm = Params()
    ref = ref_b.ReferenceUnknownSearch(world, cfg, prm)
    room_b = ref.all_centres[:, 0] > 2.1
    door = np.zeros(ref.shape, bool)
    door[20, 22:31, :13] = True
    door = door.reshape(-1)
    xy = np.asarray(world.positions)
    # beside the wall, far from the door: its near field knows free voxels behind the wall
    beside = int(np.argmin(np.linalg.norm(xy - [1.55, 0.55], axis=1)))
    room_a = np.flatnonzero(xy[:, 0] < 2.0)
    key = jax.random.PRNGKey(fresh_seed)
    draws = sim.draw_episodes(key, world, cfg, prm, 8)
    starts = jax.random.choice(jax.random.fold_in(key, 1), room_a, (8,)).at[:3].set(beside)
    draws = sim.Draws(**{**vars(draws), "start_position": starts.astype(jnp.int32)})
    states = _steps(world, cfg, prm, draws)
    adm = np.asarray(world.admissible_index)
    behind_unjoined = False
    for t, after in enumerate(states):
        for e in range(8):
            if t > 0 and states[t - 1].done[e]:
                continue
            k1, region = after.known_map[e], after.region[e]
            visited = np.flatnonzero(after.visited[e])
            np.testing.assert_array_equal(
                region, ref.grow(k1, np.zeros_like(region), list(visited))
            )
            if not (region & door).any():
                assert not (region & room_b).any()
            b_known = (k1 == 1) & room_b & ~region
            behind_unjoined |= bool(b_known.any() and not (k1[door] == 1).any())
            assert (after.p[e][~region[adm]] == 0).all()
            np.testing.assert_allclose(after.p[e].sum() + after.p_out[e], 1.0, rtol=2e-5)
            if t == 0:
                continue
            before = states[t - 1]
            k0 = before.known_map[e]
            assert np.all(k1[k0 > 0] == k0[k0 > 0]) and (k1 > 0).sum() >= (k0 > 0).sum()
            assert np.all(region[before.region[e]])
            if after.moves[e] > before.moves[e]:
                there = int(after.position[e])
                travel = ref.travel_from(k0, int(before.position[e]))
                assert np.isfinite(travel[there])
                step = after.distance_m[e] - before.distance_m[e]
                np.testing.assert_allclose(step, travel[there], rtol=1e-4)
    assert behind_unjoined, "no state knew free voxels behind the wall before the door"


@pytest.mark.slow  # the door scene's oracle test covers the decisions in CI
def test_in_an_open_room_the_search_after_its_scan_is_the_known_boundary_search(fresh_seed):
    """An empty 3 x 3 m room fits in the first viewing sphere with nothing hidden: after a
    primary scan that goes on until no view maps anything new (at most all 30 views; 12 leave
    gaps in the floor between their frusta) every admissible voxel is in the region, the
    belief equals the known-boundary belief after the same looks (to 1e-6), and every later
    decision is the
    known-boundary search's from that state: "like" means the same views, positions and
    outcome as a known-boundary search whose first looks are the scan's."""
    cfg = UNKNOWN_CONFIG.replace(max_actions=50, primary_scan_looks=30)
    occ = np.zeros((31, 31, 15), bool)
    occ[0], occ[-1], occ[:, 0], occ[:, -1] = True, True, True, True
    world = boundaries.with_map(build_world_from_grid(occ, np.zeros(3), 0.1, cfg, "open"), cfg)
    prm = Params()
    ref = ref_b.ReferenceUnknownSearch(world, cfg, prm)
    key = jax.random.PRNGKey(fresh_seed)
    n = 24
    res = sim.run_episodes(key, world, cfg, prm, n)
    draws = jax.tree.map(np.asarray, sim.draw_episodes(key, world, cfg, prm, n))
    adm = np.asarray(world.admissible_index)
    compared = 0
    for i in range(n):
        start = int(draws.start_position[i])
        scan = ref.scan[start]
        known = ref.mark(np.zeros(len(ref.occ_flat), np.uint8), ref.near_field(start))
        for v in scan:
            known = ref.mark(known, ref.seen_by(start, v))
        region = ref.grow(known, np.zeros(len(known), bool), [start])
        assert region[adm].all(), "the scan left admissible voxels out of the region"
        k = int(res.actions[i])
        views = np.asarray(res.view_log[i][:k]).tolist()
        positions = np.asarray(res.position_log[i][:k]).tolist()
        if k <= len(scan):
            continue  # found during the scan
        # the known-boundary oracle, forced through the scan's looks first
        p_out = float(prm.p_out)
        p = np.full(world.num_admissible, (1 - p_out) / world.num_admissible)
        for v in scan:
            p, p_out = ref.after_miss(p, p_out, start, v)
        if compared < 2:  # the belief after the scan, stepped in JAX
            one = jax.tree.map(lambda x, i=i: jnp.asarray(x[i : i + 1]), draws)
            after = _steps(world, cfg, prm, one)[len(scan)]
            assert int(after.scan_looks[0]) == len(scan) and not after.done[0]
            np.testing.assert_allclose(after.p[0], p, atol=1e-6)
            np.testing.assert_allclose(after.p_out[0], p_out, rtol=1e-5)
        pos, (pan, tilt) = start, ref.angles[scan[-1]]
        want_v, want_p = list(scan), [start] * len(scan)
        found, just_moved = False, False
        while len(want_v) < cfg.max_actions and not found:
            if not just_moved and ref.must_move(p, pos):
                new = ref.where_to_move(p, pos)
                if new >= 0:
                    pos, just_moved = new, True
                    continue
            just_moved = False
            view = ref.where_to_look(p, pos, pan, tilt)
            pan, tilt = ref.angles[view]
            want_v.append(view)
            want_p.append(pos)
            b = ref.true_b(pos, view, int(draws.target_index[i]), float(draws.target_yaw[i]))
            found = draws.detect_u[i][len(want_v) - 1] < b
            if not found:
                p, p_out = ref.after_miss(p, p_out, pos, view)
        assert views == want_v and positions == want_p, i
        assert bool(res.found[i]) == found
        compared += 1
    assert compared >= n // 4  # the others were found during the scan


def test_chunks_slots_and_seeds_reproduce_unknown_boundary_runs(mapped_room):
    """Episode i depends only on the key and i: the same with 3 slots as with 16 (slots
    refilled with each episode's own start map), from another first episode, and again bit for
    bit;
    a second call with a new key does not compile again."""
    key = jax.random.PRNGKey(11)
    cfg = UNKNOWN_CONFIG
    whole = sim.run_episodes(key, mapped_room, cfg, Params(), 16)
    slots = sim.run_episodes(key, mapped_room, cfg, Params(), 16, options=ExecOptions(slots=3))
    later = sim.run_episodes(key, mapped_room, cfg, Params(), 16, first_episode=8)
    again = sim.run_episodes(key, mapped_room, cfg, Params(), 16)
    for name, a in vars(whole).items():
        np.testing.assert_array_equal(np.asarray(a), np.asarray(getattr(slots, name)), name)
        np.testing.assert_array_equal(np.asarray(a)[8:], np.asarray(getattr(later, name))[:8], name)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(getattr(again, name)), name)
    size = sim.run_with_tables._cache_size()
    sim.run_episodes(jax.random.PRNGKey(12), mapped_room, cfg, Params(theta_move=0.1), 16)
    assert sim.run_with_tables._cache_size() == size
    assert (np.asarray(whole.primary_scan_looks) > 0).all()


def test_unknown_boundaries_refuse_what_they_cannot_run(mapped_room):
    cfg = UNKNOWN_CONFIG
    with pytest.raises(ConfigError, match="boundaries"):
        StaticConfig(boundaries="partly")
    with pytest.raises(ConfigError, match="primary_scan_looks = 31 exceeds the 30 views"):
        check_compatible(StaticConfig(primary_scan_looks=31), Params())
    other_tilts = Params(view=ViewGeometry(tilt_rad=(-0.3, 0.0, 0.3)))
    with pytest.raises(ConfigError, match=r"Params\.view\.tilt_rad = .* map tables were built"):
        sim.check_run(mapped_room, cfg, other_tilts)
    with pytest.raises(ConfigError, match="viewing_radius_m"):
        Params(viewing_radius_m=0.0)
    bare = load_world("room", cfg)
    tables = sim.view_tables(bare, cfg, Params())
    with pytest.raises(ConfigError, match="map tables"):
        sim.check_run(bare, cfg, Params())
    with pytest.raises(ConfigError, match="map tables"):
        sim.run_traced(jax.random.PRNGKey(0), bare, Params(), jnp.arange(2), cfg)
    with pytest.raises(ConfigError, match="primary_scan_looks"):
        sim.check_run(mapped_room, cfg.replace(primary_scan_looks=4), Params())
    with pytest.raises(ConfigError, match="score_kernel"):
        sim.check_run(mapped_room, cfg, Params(), ExecOptions(score_kernel="pallas_interpret"))
    draws = sim.draw_episodes(jax.random.PRNGKey(0), mapped_room, cfg, Params(), 1)
    one = jax.tree.map(lambda x: x[0], draws)
    with pytest.raises(ConfigError, match="prior"):
        sim.reset_from_draws(one, mapped_room, cfg, Params(), (jnp.ones(3), jnp.float32(0)))
    no_sight = boundaries.with_map(bare, cfg, lines_of_sight=False)
    with pytest.raises(ValueError, match="Observation.mapped"):  # its looks need frames
        sim.run_episodes(jax.random.PRNGKey(0), no_sight, cfg, Params(), 2)
    del tables


def test_a_small_viewing_sphere_bounds_the_region(mapped_room):
    """With a 1.2 m viewing radius the region stays inside the visited cameras' spheres at
    every step, though the looks map farther."""
    prm = Params(viewing_radius_m=1.2)
    draws = sim.draw_episodes(jax.random.PRNGKey(3), mapped_room, UNKNOWN_CONFIG, prm, 4)
    centres = np.asarray(geometry.voxel_centres(mapped_room.shape, mapped_room.origin, 0.1))
    cams = np.asarray(boundaries.cameras(mapped_room))
    beyond = False
    for state in _steps(mapped_room, UNKNOWN_CONFIG, prm, draws):
        for e in range(4):
            near = np.zeros(len(centres), bool)
            for j in np.flatnonzero(state.visited[e]):
                near |= np.linalg.norm(centres - cams[j], axis=1) <= 1.2 + 1e-6
            assert not state.region[e][~near].any() and state.region[e].any()
            beyond |= bool(((state.known_map[e] == 1) & ~near).any())
    assert beyond
