"""5.4's figures: Fig. 22 / 23, how the seeds end, and the Kaplan-Meier curves.

Drawn from the record's numbers and the studies' histories alone
(``active_vs_random.analyse``), so ``--reanalyse`` redraws them from saved
studies.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aicsm_jax import plots
from aicsm_jax.experiments.common import fig_name, save_figure, subplots

LEARNERS = ("active", "random")  # the two studies, in the order they are drawn
STUCK, HIGH = 0.2, 0.8  # final success rates that split the seeds' outcomes


def outcome_figure(outcomes: dict, task_name: str, n_seeds: int, units: str = ""):
    """Left: final success rate per seed; right: where each group practised
    (task parameters in ``units``, the task's)."""
    fig, (ax1, ax2) = subplots(1, 2, figsize=(12, 4.2))
    bins = np.linspace(0, 1, 11)
    colors = {"active": "tab:blue", "random": "tab:grey"}
    for k in LEARNERS:
        if k not in outcomes:
            continue
        ax1.hist(
            outcomes[k]["final_success_per_seed"],
            bins=bins,
            alpha=0.6,
            color=colors[k],
            label=f"{k}: {outcomes[k]['stuck_pct']:.0f} % below {STUCK:.0%}, "
            f"{outcomes[k]['high_pct']:.0f} % from {HIGH:.0%}",
        )
    ax1.set_xlabel(
        "success rate after the last update (fraction of the grid's task parameters)"
    )
    ax1.set_ylabel("seeds")
    ax1.set_title(f"{task_name}: how the {n_seeds} seeds end")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    styles = [
        ("active", "high", "tab:blue", "-", f"active, ended >= {HIGH:.0%}"),
        ("active", "stuck", "tab:red", "-", f"active, ended < {STUCK:.0%}"),
        ("random", "all", "tab:grey", "--", "random, all seeds"),
    ]
    grid = np.asarray(
        next(outcomes[k] for k in LEARNERS if k in outcomes)["tau_values"], float
    )
    if grid.ndim == 2:  # k task parameters: one point per grid entry, labelled
        x = np.arange(len(grid))
        ax2.set_xticks(x, ["/".join(f"{v:g}" for v in g) for g in grid])
        ax2.tick_params(axis="x", labelrotation=90, labelsize=7)
    else:
        x = grid
    for k, g, c, ls, lab in styles:
        if k in outcomes and any(outcomes[k]["practised_share"][g]):
            oc = outcomes[k]
            ax2.plot(
                x,
                100 * np.asarray(oc["practised_share"][g]),
                marker="o",
                color=c,
                ls=ls,
                label=lab,
            )
    unit = f" ({units}{' each' if grid.ndim == 2 else ''})" if units else ""
    ax2.set_xlabel(f"task parameter practised{unit}, after the initial run")
    ax2.set_ylabel("share of policy updates (%)")
    ax2.set_title("where the practice went")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def comparison_figure(fig_no: str, task_name: str, results: dict, big: dict):
    """Fig. 22 or 23: skill performance and success rate of the two studies,
    mean +- 1 std over seeds, each band cut to its quantity's range; a dashed
    line at the active study's median updates to success (``big``: the
    statistics of all seeds)."""
    fig, (ax1, ax2) = subplots(1, 2, figsize=(11, 4.2))
    for k, color in (("active", "tab:blue"), ("random", "0.45")):
        S = len(results[k]["sp_exp"])
        sp = np.asarray(results[k]["sp_exp"])
        plots.mean_band(ax1, sp, f"{k} ({S} seeds)", color, clip=(0.0, 1.0))
        sr = 100 * np.asarray(results[k]["success_rate"])
        plots.mean_band(ax2, sr, k, color, clip=(0.0, 100.0))
    if big["at_update_is_active_median"]:
        for ax in (ax1, ax2):
            ax.axvline(
                big["at_update"],
                color="tab:blue",
                ls="--",
                lw=1,
                label=f"active: median updates to success ({big['at_update']})",
            )
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("skill performance, eq. (32) with eq. (41)")
    ax1.set_title(f"{fig_no}: {task_name}, active (blue) vs random (grey), +-1 std")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_xlabel("policy updates")
    ax2.set_ylabel("task parameters with success (%)")
    ax2.set_ylim(-5, 105)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    return fig


def figures(task, o, results: dict, n: dict, out: Path) -> dict:
    """Fig. 22 or 23 (skill performance and success rate) and the outcomes."""
    S = int(o.seeds)
    fig_no = "Fig. 23" if task.name == "basketball" else "Fig. 22"
    big = n["by_seed_count"][str(S)]
    fig = comparison_figure(fig_no, task.name, results, big)
    return {
        fig_no: save_figure(fig, out / fig_name(fig_no, "active_vs_random")),
        "outcomes": save_figure(
            outcome_figure(n["outcomes"], task.name, S, task.units),
            out / "outcomes.png",
        ),
        "kaplan_meier": save_figure(
            km_figure(big, task.name, S, int(o.updates)), out / "kaplan_meier.png"
        ),
    }


def km_figure(big: dict, task_name: str, n_seeds: int, U: int):
    """Kaplan-Meier: share of seeds that have succeeded on every tau, by update."""
    fig, ax = subplots(figsize=(6.5, 4.2))
    for k, color in (("active", "tab:blue"), ("random", "0.45")):
        km = big["kaplan_meier"][k]
        t = [0.0, *km["t"], U + 1.0]  # past U, so a success at U shows
        f = [0.0, *(1 - np.asarray(km["survival"])), 1 - (km["survival"] or [1])[-1]]
        lo = [0.0, *(1 - np.asarray(km["high"])), 1 - (km["high"] or [1])[-1]]
        hi = [0.0, *(1 - np.asarray(km["low"])), 1 - (km["low"] or [1])[-1]]
        ax.step(t, 100 * np.asarray(f), where="post", color=color, label=k)
        ax.fill_between(
            t,
            100 * np.asarray(lo),
            100 * np.asarray(hi),
            step="post",
            color=color,
            alpha=0.2,
        )
    ax.set_xlabel("policy updates (the initial ones on tau0 included)")
    ax.set_ylabel("seeds with success on every tau (%)")
    ax.set_xlim(0, U + 0.5)
    ax.set_ylim(-2, 102)
    ax.set_title(
        f"{task_name}: Kaplan-Meier, {n_seeds} seeds per learner, 95 % bands; "
        f"log-rank p = {big['logrank']['p']:.2g}",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
