"""Paired attention-off / attention-on results: the paper's Table I, paired shares and plots.

Input: result columns (``jaxsearch.results.read_table`` of ``episodes.parquet``) with one row per
(scene, placement, attention) and at least scene, placement, attention, found, actions, time_s,
distance_m, moved.  NM = found before the first move, M = moved at least once (per condition,
as in the paper); means are over found episodes, with 95% intervals (normal approximation);
shares of paired placements with Wilson intervals.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxsearch.results import format_ci, mean_ci95, wilson_ci95

# Rasouli & Tsotsos, Table I: 106 searches on a Pioneer 3 in three offices
PAPER_TABLE1 = {
    "off": {
        "NM": {"actions": 2.03, "time_min": 2.19, "distance_m": 0.0},
        "M": {"actions": 10.50, "time_min": 19.33, "distance_m": 11.85},
        "overall": {"actions": 8.30, "time_min": 14.97, "distance_m": 8.91},
    },
    "on": {
        "NM": {"actions": 2.03, "time_min": 2.23, "distance_m": 0.0},
        "M": {"actions": 8.49, "time_min": 15.03, "distance_m": 9.81},
        "overall": {"actions": 6.79, "time_min": 11.68, "distance_m": 7.28},
    },
}
PAPER_FEWER_ACTIONS = 0.77
GROUPS = ("NM", "M", "overall")
METRICS = (
    ("actions", "No. actions", 1.0),
    ("time_s", "Time (min)", 1 / 60),
    ("distance_m", "Distance travelled (m)", 1.0),
)


def condition(cols: dict[str, np.ndarray], on: bool, by: str = "attention"):
    """The rows of ``cols`` whose bool column ``by`` is ``on``."""
    keep = cols[by].astype(bool) == on
    return {k: v[keep] for k, v in cols.items()}


def pairs(cols: dict[str, np.ndarray], by: str = "attention") -> dict[str, np.ndarray]:
    """Paired columns: one entry per (scene, placement) present in both conditions (the bool
    column ``by`` False and True), with ``*_off`` and ``*_on`` for found, actions, time_s,
    distance_m, moved."""
    off, on = condition(cols, False, by), condition(cols, True, by)
    key_off = {
        (s, int(p)): i for i, (s, p) in enumerate(zip(off["scene"], off["placement"], strict=True))
    }
    idx_off, idx_on = [], []
    for j, (s, p) in enumerate(zip(on["scene"], on["placement"], strict=True)):
        i = key_off.get((s, int(p)))
        if i is not None:
            idx_off.append(i)
            idx_on.append(j)
    io, jo = np.asarray(idx_off, int), np.asarray(idx_on, int)
    out = {"scene": off["scene"][io], "placement": off["placement"][io]}
    for name in ("found", "actions", "time_s", "distance_m", "moved"):
        out[f"{name}_off"] = off[name][io]
        out[f"{name}_on"] = on[name][jo]
    return out


def summarize_paired(cols: dict[str, np.ndarray]) -> dict[str, Any]:
    """Table I for both conditions plus the paired comparison (a JSON-able dict)."""
    out: dict[str, Any] = {"conditions": {}}
    for label, on in (("off", False), ("on", True)):
        c = condition(cols, on)
        found = c["found"].astype(bool)
        moved = c["moved"].astype(bool)
        cond: dict[str, Any] = {
            "episodes": int(len(found)),
            "success": wilson_ci95(int(found.sum()), len(found)),
        }
        for group, mask in (("NM", found & ~moved), ("M", found & moved), ("overall", found)):
            cond[group] = {"n": int(mask.sum())}
            for metric, _, _ in METRICS:
                cond[group][metric] = mean_ci95(c[metric][mask])
        if "false_alarm" in c:
            cond["false_alarms"] = int(c["false_alarm"].astype(bool).sum())
        out["conditions"][label] = cond
    p = pairs(cols)
    both = p["found_off"].astype(bool) & p["found_on"].astype(bool)
    a0, a1 = p["actions_off"][both], p["actions_on"][both]
    n = int(both.sum())
    nm = ~p["moved_off"].astype(bool)[both] & ~p["moved_on"].astype(bool)[both]
    out["paired"] = {
        "placements": int(len(p["scene"])),
        "found_in_both": n,
        "fewer_actions_with_attention": wilson_ci95(int((a1 < a0).sum()), n),
        "same_actions": wilson_ci95(int((a1 == a0).sum()), n),
        "more_actions_with_attention": wilson_ci95(int((a1 > a0).sum()), n),
        "actions_difference_on_minus_off": mean_ci95((a1 - a0).astype(float)),
        "no_move_in_both": int(nm.sum()),
        "no_move_identical_actions": wilson_ci95(int((a1[nm] == a0[nm]).sum()), int(nm.sum())),
        "move": _shares(a0[~nm], a1[~nm]),
    }
    out["paper"] = {"table1": PAPER_TABLE1, "fewer_actions_with_attention": PAPER_FEWER_ACTIONS}
    return out


def _shares(a0: np.ndarray, a1: np.ndarray) -> dict[str, Any]:
    """Paired shares and mean difference of actions without (a0) and with (a1) attention."""
    n = len(a0)
    return {
        "pairs": int(n),
        "fewer_actions_with_attention": wilson_ci95(int((a1 < a0).sum()), n),
        "same_actions": wilson_ci95(int((a1 == a0).sum()), n),
        "more_actions_with_attention": wilson_ci95(int((a1 > a0).sum()), n),
        "actions_difference_on_minus_off": mean_ci95((a1 - a0).astype(float)),
    }


def format_table1(summary: dict[str, Any], title: str = "") -> str:
    """Markdown in the paper's layout, ours (mean [95% CI]) beside the paper's value."""
    lines = [f"## {title}", ""] if title else []
    lines.append("| method | factor | NM | M | overall |")
    lines.append("| --- | --- | --- | --- | --- |")
    for label, name in (("off", "Search without attention"), ("on", "Search with attention")):
        cond = summary["conditions"][label]
        paper = summary["paper"]["table1"][label]
        lines.append(
            f"| **{name}** | searches (found / run) | "
            + " | ".join(str(cond[g]["n"]) for g in GROUPS[:2])
            + f" | {cond['overall']['n']} / {cond['episodes']} |"
        )
        for metric, factor, scale in METRICS:
            key = "time_min" if metric == "time_s" else metric
            cells = [
                f"{format_ci(cond[g][metric], scale)} (paper {paper[g][key]:.2f})" for g in GROUPS
            ]
            lines.append(f"| | {factor} | " + " | ".join(cells) + " |")
    pr = summary["paired"]
    fewer = pr["fewer_actions_with_attention"]
    lines += [
        "",
        f"Paired placements found in both conditions: {pr['found_in_both']} of "
        f"{pr['placements']}. Attention needed fewer actions in {format_ci(fewer, 100)} % of them "
        f"(paper: {100 * summary['paper']['fewer_actions_with_attention']:.0f} %), the same "
        f"number in {format_ci(pr['same_actions'], 100)} %, more in "
        f"{format_ci(pr['more_actions_with_attention'], 100)} %. No-Move in both: "
        f"{pr['no_move_in_both']}, identical actions in "
        f"{format_ci(pr['no_move_identical_actions'], 100)} % (paper: identical).",
    ]
    mv = pr.get("move")
    if mv is not None:  # summaries written before the Move pairs were counted have none
        lines += [
            "",
            f"Move pairs (found in both, not No-Move in both; the paper's 77 % counts these): "
            f"{mv['pairs']}. Attention needed fewer actions in "
            f"{format_ci(mv['fewer_actions_with_attention'], 100)} %, the same number in "
            f"{format_ci(mv['same_actions'], 100)} %, more in "
            f"{format_ci(mv['more_actions_with_attention'], 100)} %; actions with minus "
            f"without attention {format_ci(mv['actions_difference_on_minus_off'])} per pair.",
        ]
    return "\n".join(lines)


def format_comparison(summaries: dict[str, dict[str, Any]]) -> str:
    """Markdown: one row per named summary (e.g. a setting and its ablations) with each
    condition's success, Move actions and the Move pairs' shares and mean difference."""
    lines = [
        "| run | success off / on (%) | Move actions off / on | Move pairs | fewer (%) | "
        "more (%) | with - without (actions) | fewer, all pairs (%) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, sm in summaries.items():
        c, pr = sm["conditions"], sm["paired"]
        mv = pr.get("move") or {}
        cells = [
            name,
            " / ".join(format_ci(c[k]["success"], 100) for k in ("off", "on")),
            " / ".join(format_ci(c[k]["M"]["actions"]) for k in ("off", "on")),
            str(mv.get("pairs", "-")),
            format_ci(mv["fewer_actions_with_attention"], 100) if mv else "-",
            format_ci(mv["more_actions_with_attention"], 100) if mv else "-",
            format_ci(mv["actions_difference_on_minus_off"]) if mv else "-",
            format_ci(pr["fewer_actions_with_attention"], 100),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_distributions(
    cols: dict[str, np.ndarray],
    path,
    by: str = "attention",
    names: tuple[str, str] = ("without attention", "with attention"),
) -> None:
    """PNG: histograms of actions, time and distance per condition (the bool column ``by``
    False and True, called ``names``; found episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    conditions = (condition(cols, False, by), condition(cols, True, by))
    found = [{k: v[c["found"].astype(bool)] for k, v in c.items()} for c in conditions]
    for ax, (metric, label, scale) in zip(axes, METRICS, strict=True):
        data = [c[metric] * scale for c in found]
        hi = max((float(d.max()) for d in data if len(d)), default=1.0)
        bins = np.linspace(0, hi, 30)
        for d, name in zip(data, names, strict=True):
            mean = f"mean {d.mean():.2f}" if len(d) else "none found"
            ax.hist(d, bins=bins, alpha=0.55, label=f"{name} ({mean})")
        ax.set_xlabel(label)
        ax.set_ylabel("found searches")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paired(
    cols: dict[str, np.ndarray],
    path,
    by: str = "attention",
    names: tuple[str, str] = ("without attention", "with attention"),
) -> None:
    """PNG: per placement, the actions of condition ``by`` True minus those of False (found in
    both), the conditions called ``names``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = pairs(cols, by)
    both = p["found_off"].astype(bool) & p["found_on"].astype(bool)
    diff = (p["actions_on"] - p["actions_off"])[both]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    lo, hi = (int(diff.min()), int(diff.max())) if len(diff) else (-1, 1)
    ax.hist(diff, bins=np.arange(lo - 0.5, hi + 1.5), color="tab:purple")
    ax.axvline(0, color="k", lw=1)
    ax.set_xlabel(f"actions {names[1]} - actions {names[0]} (per placement)")
    ax.set_ylabel("placements found in both")
    title = "no placement found in both conditions"
    if len(diff):
        title = (
            f"{names[1]}: fewer {np.mean(diff < 0):.0%}, same {np.mean(diff == 0):.0%}, "
            f"more {np.mean(diff > 0):.0%}"
        )
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
