"""Baseline policies (jaxsearch.policies.baselines): each takes its NumPy reference's decisions
on replayed draws, never an illegal one, and keeps the belief a distribution; greedy-cost is
greedy with cost-aware moves bit for bit; every policy is selectable by name and recorded."""

import json
import math
import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxsearch import planner, policies, sim
from jaxsearch.config import ConfigError, ExecOptions, Params, StaticConfig, num_views, view_angles
from jaxsearch.reference import ReferenceLookahead, ReferenceSearch, run_random, run_sweep
from jaxsearch.scene_world import load_world


def as_np(tree):
    return jax.tree.map(np.asarray, tree)


@pytest.fixture(scope="module")
def office():
    config = StaticConfig(voxel_size_m=0.1, max_actions=40)
    return load_world("office", config), config


def _check_outcome(out, res, i):
    k = int(res.actions[i])
    assert out.views == res.view_log[i][:k].tolist(), f"episode {i}"
    assert out.positions == res.position_log[i][:k].tolist(), f"episode {i}"
    assert out.found == bool(res.found[i]) and out.moves == int(res.moves[i]), f"episode {i}"
    assert math.isclose(out.time_s, float(res.time_s[i]), rel_tol=1e-4)
    assert math.isclose(out.distance_m, float(res.distance_m[i]), rel_tol=1e-4, abs_tol=1e-4)
    assert math.isclose(out.final_p_out, float(res.final_p_out[i]), rel_tol=1e-3)


def test_sweep_takes_its_references_decisions(office, fresh_seed):
    """120 episodes in the office at 100 mm (14 positions, 40 looks: every view at a position,
    then the nearest position not looked from): the same views, positions, moves, outcome and
    costs as the NumPy reference; views in range, moves only to reachable positions."""
    world, config = office
    params = Params()
    key = jax.random.PRNGKey(fresh_seed)
    res = as_np(sim.run_episodes(key, world, config, params, 120, policy=policies.Sweep()))
    draws = as_np(sim.draw_episodes(key, world, config, params, 120))
    ref = ReferenceSearch(world, config, params)
    for i in range(120):
        out = run_sweep(
            ref, int(draws.start_position[i]), int(draws.target_index[i]),
            float(draws.target_yaw[i]), draws.detect_u[i],
        )  # fmt: skip
        _check_outcome(out, res, i)
    k = res.actions
    views = np.concatenate([res.view_log[i][: k[i]] for i in range(120)])
    assert ((views >= 0) & (views < num_views(config, Params()))).all()
    assert res.moves.max() >= 1 and np.isfinite(res.distance_m).all()
    assert ((res.final_p_out > 0) & (res.final_p_out <= 1)).all()


def test_greedy_cost_is_greedy_with_cost_aware_moves(office, fresh_seed):
    """Bit for bit the rows of greedy with Params.move_by_cost on, the reference's decisions
    with it on, and other rows than greedy's without it."""
    world, config = office
    key = jax.random.PRNGKey(fresh_seed)
    cost = as_np(sim.run_episodes(key, world, config, Params(), 64, policy=policies.GreedyCost()))
    flag = as_np(sim.run_episodes(key, world, config, Params(move_by_cost=True), 64))
    for name in ("view_log", "position_log", "time_s", "distance_m", "final_p_out", "found"):
        assert getattr(cost, name).tobytes() == getattr(flag, name).tobytes(), name
    plain = as_np(sim.run_episodes(key, world, config, Params(), 64))
    assert plain.position_log.tobytes() != cost.position_log.tobytes()
    ref = ReferenceSearch(world, config, Params(move_by_cost=True))
    draws = as_np(sim.draw_episodes(key, world, config, Params(), 64))
    for i in range(64):
        _check_outcome(ref.replay(draws, i), cost, i)


def test_every_policy_is_named_and_recorded(tmp_path):
    """``jaxsearch run --policy NAME`` for the two policies that use the seam's extras (draws,
    tables; the others run the same code): rows written, the name in the record; every policy
    is found by its name; an unknown name is a one-line error listing them."""
    assert all(policies.by_name(n).name == n for n in policies.POLICIES)
    for name in ("random", "lookahead"):
        out = tmp_path / f"{name}.parquet"
        proc = subprocess.run(
            [sys.executable, "-m", "jaxsearch.cli", "run", "--scene", "room", "--voxel-mm", "100",
             "--episodes", "8", "--max-actions", "12", "--policy", name, "--quiet",
             "--out", str(out)],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert json.loads(out.with_suffix(".json").read_text())["policy"] == name
    with pytest.raises(ConfigError, match="policy = 'wander'; allowed 'greedy', 'greedy-cost'"):
        policies.by_name("wander")


def test_lookahead_of_one_look_is_greedy_bit_for_bit(office, fresh_seed):
    """H = 1, W = 1: every row field of greedy's, byte for byte."""
    world, config = office
    key = jax.random.PRNGKey(fresh_seed)
    one = as_np(sim.run_episodes(key, world, config, Params(), 48, policy=policies.Lookahead(1, 1)))
    greedy = as_np(sim.run_episodes(key, world, config, Params(), 48))
    for name in ("view_log", "position_log", "time_s", "distance_m", "final_p_out", "found"):
        assert getattr(one, name).tobytes() == getattr(greedy, name).tobytes(), name


def test_lookahead_takes_its_references_decisions(office, fresh_seed):
    """100 episodes, H = 3, W = 4, 20 looks: the same decisions and outcomes as the float64
    beam search of the reference; its looks differ from greedy's somewhere."""
    world, _ = office
    config = StaticConfig(voxel_size_m=0.1, max_actions=20)
    params = Params()
    key = jax.random.PRNGKey(fresh_seed)
    policy = policies.Lookahead(3, 4)
    assert policy.name == "lookahead-h3-w4" and policies.Lookahead().name == "lookahead"
    res = as_np(sim.run_episodes(key, world, config, params, 100, policy=policy))
    draws = as_np(sim.draw_episodes(key, world, config, params, 100))
    ref = ReferenceLookahead(ReferenceSearch(world, config, params), 3, 4)
    for i in range(100):
        _check_outcome(ref.replay(draws, i), res, i)
    greedy = as_np(sim.run_episodes(key, world, config, params, 100))
    assert greedy.view_log.tobytes() != res.view_log.tobytes()
    with pytest.raises(ConfigError, match="horizon = 0; allowed 1..8"):
        policies.Lookahead(0, 4)


def test_lookahead_with_moves_takes_its_references_decisions(office, fresh_seed):
    """100 episodes, H = 2, W = 2, moves in the sequences: the same decisions and outcomes as
    the float64 reference; it moves, and its moves are not greedy's."""
    world, _ = office
    config = StaticConfig(voxel_size_m=0.1, max_actions=20)
    params = Params()
    key = jax.random.PRNGKey(fresh_seed)
    policy = policies.Lookahead(2, 2, moves=True)
    assert policy.name == "lookahead-h2-w2-moves" and policies.by_name("lookahead-moves").moves
    res = as_np(sim.run_episodes(key, world, config, params, 100, policy=policy))
    draws = as_np(sim.draw_episodes(key, world, config, params, 100))
    ref = ReferenceLookahead(ReferenceSearch(world, config, params), 2, 2, moves=True)
    for i in range(100):
        _check_outcome(ref.replay(draws, i), res, i)
    assert res.moves.sum() > 0
    plain = as_np(
        sim.run_episodes(key, world, config, params, 100, policy=policies.Lookahead(2, 2))
    )
    assert plain.position_log.tobytes() != res.position_log.tobytes()
    with pytest.raises(ConfigError, match="horizon = 1 with moves"):
        policies.Lookahead(1, 4, moves=True)


@pytest.mark.parametrize("policy", [policies.Lookahead(3, 4), policies.Lookahead(2, 2, True)])
def test_lookahead_decides_a_batch_as_it_decides_each_episode(office, policy, fresh_seed):
    """decide_batch (the loops' path: a position's table read once per tile of episodes) takes
    decide's decisions, vmapped, on random beliefs, positions, pan/tilt and just-moved flags,
    with tiles of 4 (several per position) and the automatic tile; finished episodes get a look
    with view 0."""
    world, config = office
    rng = np.random.default_rng(fresh_seed)
    params = Params()
    tables = sim.view_tables(world, config, params)
    draws = sim.draw_episodes(jax.random.key(int(rng.integers(1 << 30))), world, config, params, 30)
    state = jax.vmap(lambda d: sim.reset_from_draws(d, world, config, params))(draws)
    angles = np.asarray(view_angles(config, params))
    p = rng.dirichlet(np.full(world.num_admissible, 0.3), 30) * (1 - float(params.p_out))
    state = sim.EpisodeState(**{
        **vars(state),
        "p": jax.numpy.asarray(p, jax.numpy.float32),
        "position": jax.numpy.asarray(rng.integers(0, world.num_positions, 30), jax.numpy.int32),
        "pan": jax.numpy.asarray(angles[rng.integers(0, len(angles), 30), 0]),
        "tilt": jax.numpy.asarray(angles[rng.integers(0, len(angles), 30), 1]),
        "just_moved": jax.numpy.asarray(rng.random(30) < 0.3),
        "done": jax.numpy.asarray(rng.random(30) < 0.2),
    })  # fmt: skip
    scores = jax.vmap(lambda s: planner.score_position(tables, s.position, s.p))(state)
    each = as_np(
        jax.vmap(lambda s, sc: policy.decide(s, sc, world, config, params, tables))(state, scores)
    )
    done = np.asarray(state.done)
    for tile in (4, "auto"):
        opts = ExecOptions(score_tile=tile)
        batch = as_np(
            jax.jit(lambda s, sc, o=opts: policy.decide_batch(s, sc, world, config, params,
                                                              tables, o))(state, scores)
        )  # fmt: skip
        for field in ("move", "position", "view"):
            got, want = getattr(batch, field), getattr(each, field)
            np.testing.assert_array_equal(got[~done], want[~done], err_msg=f"{field}, tile {tile}")
            assert not got[done].any(), field
    assert each.move[~done].any() == policy.moves


def test_random_takes_its_references_decisions(office, fresh_seed):
    """100 episodes: the same decisions as the reference on the episodes' own policy draws;
    views spread over all of them; the other draws (start, target, detection) are those of
    every policy; a second run gives the same rows."""
    world, config = office
    params = Params()
    key = jax.random.PRNGKey(fresh_seed)
    res = as_np(sim.run_episodes(key, world, config, params, 100, policy=policies.Random()))
    draws = as_np(sim.draw_episodes(key, world, config, params, 100))
    ref = ReferenceSearch(world, config, params)
    for i in range(100):
        out = run_random(
            ref, int(draws.start_position[i]), int(draws.target_index[i]),
            float(draws.target_yaw[i]), draws.detect_u[i], draws.policy_u[i],
        )  # fmt: skip
        _check_outcome(out, res, i)
    views = np.concatenate([res.view_log[i][: res.actions[i]] for i in range(100)])
    assert len(np.unique(views)) == num_views(config, Params()) and res.moves.max() >= 1
    greedy = as_np(sim.run_episodes(key, world, config, params, 100))
    assert greedy.target_index.tobytes() == res.target_index.tobytes()
    again = as_np(sim.run_episodes(key, world, config, params, 100, policy=policies.Random()))
    assert again.view_log.tobytes() == res.view_log.tobytes()


def _study(*args):
    """experiments/policies.py's main in this process (its compiled programs are shared)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "policies.py"
    spec = importlib.util.spec_from_file_location("policy_study", path)
    module = sys.modules.get(spec.name)
    if module is None:
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # before running it: its dataclass looks itself up
        spec.loader.exec_module(module)
    return module.main(list(args))


def test_the_policy_study_pairs_every_policy_of_a_cell_and_resumes(tmp_path, capsys):
    """experiments/policies.py at a tiny size (office1 at 100 mm, abstract, both boundaries,
    greedy and frontier): frontier only in the unknown cell, every policy of a cell on the same
    placements, the outputs written; --resume computes nothing again, and without it the folder
    is refused in one line."""
    from jaxsearch import results

    out = tmp_path / "study"
    args = ["--out", str(out), "--episodes", "3", "--chunk", "3", "--max-actions", "14",
            "--voxel-mm", "100", "--policies", "greedy", "frontier", "--quiet"]  # fmt: skip
    assert _study(*args) == 0
    cols = results.read_table(out / "episodes.parquet")
    cells = sorted(set(zip(cols["boundaries"], cols["policy"], strict=True)))
    assert cells == [("known", "greedy"), ("unknown", "frontier"), ("unknown", "greedy")]
    unknown = cols["boundaries"] == "unknown"
    for name in ("start_position", "target_x_m", "target_yaw_rad"):
        a, b = (cols[name][unknown & (cols["policy"] == p)] for p in ("greedy", "frontier"))
        np.testing.assert_array_equal(a, b)
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert set(summary) == {"abstract/known", "abstract/unknown"}
    assert set(summary["abstract/unknown"]) == {"greedy", "frontier"}
    vs = summary["abstract/unknown"]["greedy"]["vs_greedy"]  # greedy against itself
    assert vs["found_in_both"] == 0 or vs["time_s_minus_greedy"][0] == 0.0
    table = (out / "policies.md").read_text()
    assert "## abstract/unknown" in table
    assert table.index("| greedy | 3 |", table.index("unknown")) < table.index("| frontier | 3 |")
    assert (out / "survival.png").stat().st_size > 1000
    (out / "episodes.parquet").unlink()
    assert _study(*args, "--resume") == 0
    again = results.read_table(out / "episodes.parquet")
    for k, v in cols.items():
        np.testing.assert_array_equal(again[k], v, err_msg=k)
    capsys.readouterr()
    assert _study(*args) == 2
    err = capsys.readouterr().err
    assert "resume" in err and len(err.strip().splitlines()) == 1
