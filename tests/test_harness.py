"""The test harness itself: a failing test that drew a fresh seed prints the seed and the
command that replays it, and ``$JAXSEARCH_TEST_SEED`` replays that seed."""

from pathlib import Path

pytest_plugins = ("pytester",)

CONFTEST = Path(__file__).with_name("conftest.py")


def test_a_failing_fresh_seed_test_prints_its_seed_and_the_replay_command(pytester, monkeypatch):
    monkeypatch.setenv("JAXSEARCH_TEST_SEED", "12345")
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(
        test_inner="""
        def test_fails(fresh_seed):
            assert fresh_seed == -1

        def test_passes(fresh_seed):
            assert fresh_seed == 12345
        """
    )
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:xdist")
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(
        ["*fresh_seed 12345*", "replay: JAXSEARCH_TEST_SEED=12345 python -m pytest*test_fails*"]
    )
    assert "test_passes'" not in result.stdout.str()


def test_fresh_seeds_only_keeps_the_tests_that_draw_one(pytester):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(
        test_inner="""
        def test_fresh(fresh_seed):
            assert 0 <= fresh_seed < 2**30

        def test_fixed():
            pass
        """
    )
    result = pytester.runpytest_subprocess("--fresh-seeds-only", "-p", "no:xdist")
    result.assert_outcomes(passed=1, deselected=1)
