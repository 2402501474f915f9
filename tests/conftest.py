"""Shared fixtures: small worlds built once per session (CI runs on 2 CPU cores), and the fresh
seeds of the tests that draw random inputs (printed when such a test fails)."""

import os
import secrets

# XLA's CPU compiler, cheaper for tests (the suite is two-thirds compiling): LLVM at -O1, the
# legacy elemental emitters instead of the fusion emitters, no expensive LLVM passes, simpler
# copy insertion.  Fast math stays off and the tests of bit-identical chunks, slots and devices
# hold with them; results may still differ in their last bits from XLA's defaults (-O0 made
# one chunk size's unknown-boundary rows differ from another's, so it is not used), which the
# jaxsearch command keeps.  test_episode.py and test_relaxed.py together took 314 s with the
# last three and 216 s with -O1 too (2026-12-22, the 2-core VM).
os.environ.setdefault(
    "XLA_FLAGS",
    "--xla_cpu_multi_thread_eigen=true --xla_backend_optimization_level=1 "
    "--xla_cpu_use_fusion_emitters=false --xla_llvm_disable_expensive_passes=true "
    "--xla_cpu_copy_insertion_use_region_analysis=false",
)
# one persistent compilation cache for the session, shared with the subprocesses and notebook
# kernels that the tests start (they inherit the environment): a program that a test compiled
# is loaded, not compiled again, by a later process (tests/test_table1.py)
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import tempfile

    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxsearch-jit-cache-")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "2")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

from jaxsearch.config import Params, StaticConfig  # noqa: E402
from jaxsearch.scene_world import load_world  # noqa: E402

settings.register_profile("ci", deadline=None, max_examples=40, derandomize=False)
settings.load_profile("ci")


SEED_VARIABLE = "JAXSEARCH_TEST_SEED"


def _draw_seed() -> int:
    """A fresh seed in [0, 2^30), or ``$JAXSEARCH_TEST_SEED`` to replay a failure."""
    given = os.environ.get(SEED_VARIABLE)
    return int(given) if given else secrets.randbits(30)


@pytest.fixture
def fresh_seed() -> int:
    """A new seed for each test that draws random inputs; a failure prints it (see
    :func:`pytest_runtest_makereport`) with the command that replays the case."""
    return _draw_seed()


@pytest.fixture(scope="module")
def module_seed() -> int:
    """:func:`fresh_seed` for module-scoped fixtures (one draw per module)."""
    return _draw_seed()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test that used a fresh seed reports it and how to replay it."""
    report = yield
    if report.failed:
        funcargs = getattr(item, "funcargs", {})
        for name in ("fresh_seed", "module_seed"):
            if name in funcargs:
                replay = f"{SEED_VARIABLE}={funcargs[name]} python -m pytest '{item.nodeid}'"
                report.sections.append((f"{name} {funcargs[name]}", f"replay: {replay}"))
    return report


@pytest.fixture(scope="session")
def coarse_config() -> StaticConfig:
    """100 mm voxels: the same algorithm on 8x fewer voxels, for fast tests."""
    return StaticConfig(voxel_size_m=0.1, max_actions=30)


@pytest.fixture(scope="session")
def coarse_room(coarse_config):
    return load_world("room", coarse_config)


@pytest.fixture(scope="session")
def default_config() -> StaticConfig:
    return StaticConfig(max_actions=40)


@pytest.fixture(scope="session")
def room(default_config):
    """The built-in 4 x 3 x 2 m room at the paper's 50 mm voxels."""
    return load_world("room", default_config)


@pytest.fixture(scope="session")
def params() -> Params:
    return Params()


# Seconds each module took on the 2-core VM (2026-12-22, both workers busy; from --durations),
# used only to hand the modules to the two xdist workers largest first
# (``--no-loadscope-reorder`` keeps this order), so that both finish together; xdist's own
# order, by number of tests, left one worker alone for minutes.
MODULE_SECONDS = {
    "test_robot_session.py": 220,  # with the MCAP replay and the rosbridge session (estimate)
    "test_bench.py": 180,
    "test_episode.py": 177,
    "test_boundaries.py": 147,
    "test_recognizer.py": 144,
    "test_rendered.py": 141,
    "test_policies.py": 156,
    "test_attention_episodes.py": 119,
    "test_attention.py": 116,
    "test_table2.py": 107,
    "test_table1.py": 104,
    "test_relaxed.py": 104,
    "test_parallel.py": 98,
    "test_tuning.py": 87,
    "test_expected.py": 77,
    "test_cli.py": 58,
    "test_tile_kernel.py": 46,
    "test_placement.py": 39,
    "test_depth_map.py": 34,
    "test_scenes.py": 18,
    "test_bad_inputs.py": 18,
    "test_probes.py": 17,
    "test_robot_stereo.py": 16,
    "test_world.py": 13,
    "test_belief.py": 13,
    "test_planner.py": 11,
    "test_geometry.py": 11,
    "test_render.py": 10,
    "test_region.py": 9,
    "test_architecture.py": 9,
    "test_ros_bags.py": 8,
    "test_rosbridge.py": 5,
    "test_view3d.py": 45,
}


def pytest_addoption(parser):
    parser.addoption(
        "--fresh-seeds-only",
        action="store_true",
        help="run only the tests that draw fresh random inputs (for repeated flake runs: "
        "experiments/flake_runs.sh)",
    )


def pytest_collection_modifyitems(session, config, items):
    """Order the modules by MODULE_SECONDS, largest first (others after, as collected); the
    tests inside a module keep their order.  ``--fresh-seeds-only`` keeps only the tests that
    use a fresh seed."""
    if config.getoption("--fresh-seeds-only"):
        fresh = [it for it in items if {"fresh_seed", "module_seed"} & set(it.fixturenames)]
        config.hook.pytest_deselected(items=[it for it in items if it not in fresh])
        items[:] = fresh
    rank = {}
    for item in items:
        rank.setdefault(item.path.name, len(rank))
    items.sort(key=lambda it: (-MODULE_SECONDS.get(it.path.name, 0), rank[it.path.name]))
