"""The paired Table I summary: shares over all pairs and over Move pairs, by hand and against a
loop over random rows, and the comparison table of several runs."""

import numpy as np

from jaxsearch import paired


def _cols(found, actions, moved):
    """Rows of placements 0..n-1 in one scene: ``found``, ``actions`` and ``moved`` are
    (off, on) pairs of per-placement lists."""
    n = len(found[0])
    out = {k: [] for k in ("scene", "placement", "attention", "found", "actions", "moved")}
    for on in (0, 1):
        out["scene"] += ["s"] * n
        out["placement"] += list(range(n))
        out["attention"] += [bool(on)] * n
        out["found"] += list(found[on])
        out["actions"] += list(actions[on])
        out["moved"] += list(moved[on])
    cols = {k: np.asarray(v) for k, v in out.items()}
    cols["time_s"] = cols["actions"] * 10.0
    cols["distance_m"] = cols["actions"] * 0.5
    return cols


def test_move_pairs_by_hand():
    """Five placements: one No-Move in both (2 actions each), three Move pairs (fewer, more,
    fewer with attention), one not found with attention (left out of every share)."""
    found = ([1, 1, 1, 1, 1], [1, 1, 1, 1, 0])
    actions = ([2, 10, 6, 9, 7], [2, 7, 8, 4, 60])
    moved = ([0, 1, 1, 1, 1], [0, 1, 1, 0, 1])
    pr = paired.summarize_paired(_cols(found, actions, moved))["paired"]
    assert pr["found_in_both"] == 4 and pr["no_move_in_both"] == 1
    assert pr["fewer_actions_with_attention"][0] == 2 / 4
    mv = pr["move"]
    assert mv["pairs"] == 3
    assert mv["fewer_actions_with_attention"][0] == 2 / 3
    assert mv["more_actions_with_attention"][0] == 1 / 3
    assert mv["same_actions"][0] == 0.0
    assert np.isclose(mv["actions_difference_on_minus_off"][0], (-3 + 2 - 5) / 3)


def test_move_pairs_against_a_loop(fresh_seed):
    """Random rows: the Move pairs' counts and mean difference equal a loop over placements."""
    rng = np.random.default_rng(fresh_seed)
    n = 200
    found = tuple(rng.random(n) < 0.8 for _ in range(2))
    moved = tuple(rng.random(n) < 0.6 for _ in range(2))
    actions = tuple(rng.integers(1, 30, n) for _ in range(2))
    mv = paired.summarize_paired(_cols(found, actions, moved))["paired"]["move"]
    diffs = [
        int(actions[1][i]) - int(actions[0][i])
        for i in range(n)
        if found[0][i] and found[1][i] and (moved[0][i] or moved[1][i])
    ]
    assert mv["pairs"] == len(diffs)
    assert mv["fewer_actions_with_attention"][0] == np.mean(np.asarray(diffs) < 0)
    assert mv["more_actions_with_attention"][0] == np.mean(np.asarray(diffs) > 0)
    assert np.isclose(mv["actions_difference_on_minus_off"][0], np.mean(diffs))
    lo, hi = mv["actions_difference_on_minus_off"][1:]
    assert lo < np.mean(diffs) < hi


def test_comparison_table_has_a_row_per_run():
    found = ([1, 1, 1], [1, 1, 1])
    one = paired.summarize_paired(_cols(found, ([2, 10, 6], [2, 7, 8]), ([0, 1, 1], [0, 1, 1])))
    two = paired.summarize_paired(_cols(found, ([3, 9, 9], [3, 5, 5]), ([0, 1, 1], [0, 1, 1])))
    table = paired.format_comparison({"setting": one, "ablation": two}).splitlines()
    assert len(table) == 4 and table[2].startswith("| setting |")
    assert "| 2 |" in table[2] and "50.00" in table[2]  # 2 Move pairs, 1 of them fewer
    assert "-4.00" in table[3]  # both ablation Move pairs 4 actions fewer
    text = paired.format_table1(one, "t")
    assert "Move pairs" in text and "the paper's 77 %" in text
