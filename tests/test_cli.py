import argparse
import functools
import json
import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxsearch import results
from jaxsearch.cli import fit_scoring, main, scoring_choice
from jaxsearch.config import ExecOptions
from jaxsearch.montecarlo import run_monte_carlo


def test_help_lists_commands():
    out = subprocess.run(
        [sys.executable, "-m", "jaxsearch.cli", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "run" in out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "jaxsearch.cli", "run", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "--episodes" in out.stdout and "--theta-move" in out.stdout


SMALL_RUN = (
    "run --scene room --voxel-mm 100 --episodes 40 --chunk 16 --seed 4 --max-actions 30 --quiet"
)


def test_run_writes_rows_config_and_table(tmp_path, capsys):
    out = tmp_path / "room.parquet"
    assert main(SMALL_RUN.split() + ["--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| actions |" in printed and "found within budget" in printed
    cols = results.read_table(out)
    for name in (
        "episode",
        "seed",
        "scene",
        "found",
        "actions",
        "time_s",
        "distance_m",
        "moves",
        "moved",
    ):
        assert name in cols
    assert cols["episode"].tolist() == list(range(40)) and set(cols["seed"]) == {4}
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["seed"] == 4 and meta["config"]["voxel_size_m"] == 0.1 and "jax" in meta
    assert meta["params"]["theta_move"] == 0.05
    assert not (tmp_path / "room.parquet.chunks").exists()
    # CSV too, same rows
    assert main(SMALL_RUN.split() + ["--out", str(tmp_path / "room.csv")]) == 0
    csv = results.read_table(tmp_path / "room.csv")
    assert np.allclose(csv["time_s"], cols["time_s"]) and (csv["actions"] == cols["actions"]).all()


def test_unknown_boundary_run_records_its_model_and_columns(tmp_path, capsys):
    """``--boundaries unknown``: the rows carry the mode and the map's columns, the record its
    config, and the table a line on the scan and the map."""
    out = tmp_path / "u.parquet"
    argv = SMALL_RUN.split() + ["--boundaries", "unknown", "--primary-scan", "6"]
    assert main(argv + ["--viewing-radius", "4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "unknown boundaries, means over all episodes: primary scan" in printed
    cols = results.read_table(out)
    assert set(cols["boundaries"]) == {"unknown"}
    assert cols["primary_scan_looks"].max() == 6 and (cols["primary_scan_looks"] >= 1).all()
    assert (cols["map_known_fraction_final"] > 0).all() and (
        cols["map_known_fraction_final"] < 1
    ).all()
    assert (cols["region_voxels_final"] > 0).all()
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["config"]["boundaries"] == "unknown" and meta["config"]["primary_scan_looks"] == 6
    assert meta["params"]["viewing_radius_m"] == 4.0
    assert meta["summary"]["unknown_boundaries"]["primary_scan_looks"] > 0
    known = tmp_path / "k.parquet"
    assert main(SMALL_RUN.split() + ["--out", str(known)]) == 0
    rows = results.read_table(known)
    assert set(rows["boundaries"]) == {"known"} and (rows["primary_scan_looks"] == 0).all()
    assert (rows["map_known_fraction_final"] == 1).all()


def test_bad_arguments_give_clear_errors(tmp_path, capsys):
    assert main(["run", "--theta-move", "3", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "Params.theta_move = 3.0 is out of range" in capsys.readouterr().err
    assert main(["run", "--scene", "nowhere", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "unknown scene 'nowhere'" in capsys.readouterr().err
    assert main(["run", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["run", "--attention", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "--attention needs frames" in capsys.readouterr().err


def test_resume_after_interruption_gives_the_same_rows(
    tmp_path, coarse_room, coarse_config, params
):
    ck = tmp_path / "ck"
    run = functools.partial(
        run_monte_carlo, coarse_room, coarse_config, params, 50, chunk=16, progress=False
    )
    full = run(seed=9)
    run(seed=9, checkpoint_dir=ck)
    (ck / "chunk-000000016.parquet").unlink()  # an interrupted run: one chunk missing
    with pytest.raises(FileExistsError, match="--resume"):
        run(seed=9, checkpoint_dir=ck)
    resumed = run(seed=9, checkpoint_dir=ck, resume=True)
    for k in full:
        assert np.array_equal(full[k], resumed[k]), k
    with pytest.raises(ValueError, match="cannot resume"):
        run(seed=10, checkpoint_dir=ck, resume=True)


def test_summary_intervals():
    m, lo, hi = results.mean_ci95(np.array([1.0, 2.0, 3.0, 4.0]))
    assert m == 2.5 and np.isclose(hi - m, 1.96 * np.std([1, 2, 3, 4], ddof=1) / 2)
    r, lo, hi = results.wilson_ci95(90, 100)
    assert r == 0.9 and 0.82 < lo < 0.84 and 0.94 < hi < 0.95


def test_rendered_run_records_mode_and_false_alarms(tmp_path, capsys):
    out = tmp_path / "rendered.csv"
    argv = (
        "run --mode rendered --attention --kappa 30 --scene office1 --episodes 6 --chunk 6 "
        "--max-actions 4 --quiet"
    )
    assert main(argv.split() + ["--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "(rendered)" in printed and "false alarms" in printed
    cols = results.read_table(out)
    assert len(cols["episode"]) == 6 and "false_alarm" in cols
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["mode"] == "rendered" and "false_alarms" in meta["summary"]
    assert cols["attention"].all() and meta["params"]["attention"]["enabled"] is True
    assert meta["params"]["attention"]["kappa"] == 30.0
    # the model is the calibrated profile, not the command line's abstract one
    from jaxsearch.calibration import load_profile

    assert meta["params"]["model"]["b_max"] == pytest.approx(load_profile()["fit"]["b_max"])


@pytest.mark.parametrize(
    "kernel, precision, backend, want",
    [
        ("auto", "auto", "gpu", ("pallas", "bf16x3")),
        ("auto", "auto", "cpu", ("xla", "highest")),
        ("xla", "auto", "gpu", ("xla", "highest")),
        ("pallas", "auto", "gpu", ("pallas", "bf16x3")),
        ("pallas_interpret", "auto", "cpu", ("pallas_interpret", "highest")),
        ("auto", "highest", "gpu", ("pallas", "highest")),
        ("xla", "bf16x3", "cpu", ("xla", "bf16x3")),  # chosen values pass as given
    ],
)
def test_auto_scoring_is_the_kernel_on_a_gpu_and_xla_elsewhere(kernel, precision, backend, want):
    assert scoring_choice(kernel, precision, backend) == want


def test_auto_scoring_falls_back_to_xla_where_dense_tables_do_not_fit(
    coarse_room, coarse_config, capsys
):
    """An "auto"-chosen kernel (as on a GPU) needs dense tables; a scene whose dense tables exceed
    dense_tables_max_bytes is scored by XLA on compact tables instead, and says so."""
    a = argparse.Namespace(score_kernel="auto", score_precision="auto")
    kernel = ExecOptions(score_kernel="pallas", score_precision="bf16x3")
    cfg = coarse_config
    assert fit_scoring(a, coarse_room, cfg, kernel) is kernel  # the room's tables fit
    small = kernel.replace(dense_tables_max_bytes=1 << 10)
    fitted = fit_scoring(a, coarse_room, cfg, small)
    assert (fitted.score_kernel, fitted.score_precision) == ("xla", "highest")
    assert "compact" in capsys.readouterr().err
    chosen = argparse.Namespace(score_kernel="pallas", score_precision="auto")
    assert fit_scoring(chosen, coarse_room, cfg, small) is small  # a chosen kernel is kept


def test_scoring_options_reach_the_run_and_its_record(tmp_path, capsys):
    small = (
        "run --scene room --voxel-mm 100 --episodes 8 --chunk 8 --seed 2 --max-actions 20 --quiet"
    )
    assert main(small.split() + ["--out", str(tmp_path / "xla.parquet")]) == 0
    meta = json.loads((tmp_path / "xla.json").read_text())  # "auto", resolved and recorded
    want_kernel = "pallas" if jax.default_backend() == "gpu" else "xla"
    assert meta["options"]["score_kernel"] == want_kernel
    assert meta["policy"] == "greedy" and "score_kernel" not in meta["config"]
    kernel = ["--score-kernel", "pallas_interpret", "--out", str(tmp_path / "kernel.parquet")]
    assert main(small.split() + kernel) == 0
    meta = json.loads((tmp_path / "kernel.json").read_text())
    assert meta["options"]["score_kernel"] == "pallas_interpret"
    want, got = (results.read_table(tmp_path / f"{n}.parquet") for n in ("xla", "kernel"))
    for name in ("found", "actions", "moves"):
        assert got[name].tolist() == want[name].tolist()  # the same decisions
    capsys.readouterr()
    if jax.default_backend() != "gpu":
        assert (
            main(small.split() + ["--score-kernel", "pallas", "--out", str(tmp_path / "g.csv")])
            == 2
        )
        assert "ExecOptions.score_kernel = 'pallas' needs a GPU" in capsys.readouterr().err


def test_model_flags_default_to_the_dataclass_defaults_and_set_their_fields(fresh_seed):
    """Every model flag's default is its field's default (in the flag's unit), and a value
    given on the command line reaches exactly that field."""
    from jaxsearch.cli import MODEL_FLAGS, build_parser, config_and_params
    from jaxsearch.config import Params, StaticConfig, params_to_dict

    parser = build_parser()
    defaults = parser.parse_args(["run"])
    config, params, options = config_and_params(defaults)
    assert config == StaticConfig() and options == ExecOptions()
    assert params_to_dict(params) == params_to_dict(Params())
    rng = np.random.default_rng(fresh_seed)
    owners = {"config": lambda c, p: c, "params": lambda c, p: p,
              "profile": lambda c, p: p.model, "attention": lambda c, p: p.attention}  # fmt: skip
    for f in MODEL_FLAGS:
        dest = f.flag.lstrip("-").replace("-", "_")
        base = getattr(defaults, dest)
        value = base + 1 if isinstance(base, int) else round(base * rng.uniform(0.9, 1.0), 6)
        args = parser.parse_args(["run", f.flag, str(value)])
        config, params, _ = config_and_params(args)
        got = getattr(owners[f.owner](config, params), f.field)
        want = {"mm": value / 1000.0, "deg": np.radians(value)}.get(f.unit, value)
        assert float(got) == pytest.approx(want, rel=1e-12), f.flag
        if f.owner == "profile":
            assert params.truth == params.model  # one profile for both


def test_the_parsers_defaults_and_choices_are_the_librarys():
    """The parser is built from jaxsearch.cli.spec without JAX; each value there mirrors the
    dataclass field or the library list it stands for."""
    from jaxsearch import config
    from jaxsearch.cli import MODEL_FLAGS, field_default, spec
    from jaxsearch.policies import GREEDY, POLICIES

    for f in MODEL_FLAGS:
        assert f.default == field_default(f), f.flag
        assert type(f.default) is type(field_default(f)), f.flag
    assert spec.SCORE_KERNELS == config.SCORE_KERNELS
    assert spec.SCORE_PRECISIONS == config.SCORE_PRECISIONS
    assert spec.POLICY_NAMES == tuple(POLICIES) and spec.DEFAULT_POLICY == GREEDY.name
    assert spec.DEFAULT_SLOTS == ExecOptions().slots
    assert spec.DEFAULT_PLACEMENT == config.StaticConfig().placement
    assert spec.PLACEMENTS == config.PLACEMENTS
    from jaxsearch.attention import PROJECTIONS, AttentionConfig
    from jaxsearch.rendered import SUPPORTS

    assert spec.SUPPORTS == SUPPORTS and spec.PROJECTIONS == PROJECTIONS
    from jaxsearch.attention import BASES

    assert spec.AIM_BASES == tuple(BASES) and spec.AIM_BASES[0] == AttentionConfig().basis
    from jaxsearch.table1 import FRAME_EDGES

    assert spec.FRAME_EDGES == FRAME_EDGES
    assert spec.SALIENCY_RULES == config.SALIENCY_RULES
    assert spec.PROJECTIONS[0] == AttentionConfig().projection
    assert spec.SALIENCY_RULES[0] == config.StaticConfig().saliency_rule
    assert spec.BOUNDARIES == config.BOUNDARIES
    assert spec.BOUNDARIES[0] == config.StaticConfig().boundaries
    with pytest.raises(config.ConfigError, match="placement"):
        config.StaticConfig(placement="anywhere")
    import inspect

    from jaxsearch.cli import build_parser
    from jaxsearch.table1 import run_table1

    table1 = build_parser().parse_args(["table1"])  # the README's main job: the study protocol
    api = inspect.signature(run_table1).parameters
    assert table1.placement == api["placement"].default == "study" and table1.episodes == 8
    for name in ("support", "projection", "saliency_rule", "seed", "kappa", "max_actions"):
        assert getattr(table1, name) == api[name].default, name


@pytest.mark.parametrize(
    "argv, code",
    [(["--help"], 0), (["run", "--help"], 0), (["table1", "--help"], 0),
     (["robot", "replay", "--help"], 0), (["run", "--episodes", "x"], 2), (["nope"], 2)],
)  # fmt: skip
def test_help_and_argument_errors_answer_without_importing_jax(argv, code):
    """``jaxsearch --help`` and argparse's errors never import JAX (which takes seconds)."""
    script = (
        "import sys\n"
        "from jaxsearch.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as exc:\n"
        "    print('exit', exc.code, sorted({m.split('.')[0] for m in sys.modules} & "
        "{'jax', 'jaxlib', 'cv2', 'mujoco'}))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip().splitlines()[-1] == f"exit {code} []", out.stdout + out.stderr


def test_runs_share_a_persistent_compilation_cache_in_the_users_cache_folder(tmp_path):
    """The second run loads the compiled program from ``$XDG_CACHE_HOME/jaxsearch/jit`` (and
    the scene's line-of-sight table from ``arrays/``); JAXSEARCH_NO_CACHE=1 leaves no cache."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    args = "run --scene room --voxel-mm 100 --episodes 8 --max-actions 9 --quiet".split()
    cmd = [sys.executable, "-m", "jaxsearch.cli", *args]
    subprocess.run([*cmd, "--out", str(tmp_path / "a.parquet")], env=env, check=True,
                   capture_output=True, timeout=600)  # fmt: skip
    jit = tmp_path / "cache" / "jaxsearch" / "jit"
    assert any(jit.iterdir())
    (entry,) = (tmp_path / "cache" / "jaxsearch" / "arrays").iterdir()  # the room's sight table
    assert entry.name.startswith("visibility-")
    off = {**env, "JAXSEARCH_NO_CACHE": "1", "XDG_CACHE_HOME": str(tmp_path / "none")}
    subprocess.run([*cmd, "--out", str(tmp_path / "b.parquet")], env=off, check=True,
                   capture_output=True, timeout=600)  # fmt: skip
    assert not (tmp_path / "none").exists()
    a, b = (results.read_table(tmp_path / f"{n}.parquet") for n in "ab")
    assert a["actions"].tolist() == b["actions"].tolist()
