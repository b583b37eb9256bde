"""5.1.2 and 5.1.3: each task learned "to the optimum", in a random order
(Fig. 14) or in da Silva et al.'s order (spatio-temporal reward GP, Fig. 15).

Both run a learner study that practises ``to_optimum`` PoWER updates per task
on ``tasks_learned`` tasks after the initial run on tau0, then ask how many
updates it took until the CSM succeeds on every task parameter.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from pathlib import Path

import numpy as np

from aicsm_jax import plots
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    Experiment,
    ExperimentOptions,
    claim,
    comparison,
    fig_name,
    save_figure,
    staged_run,
    subplots,
    task_order,
)
from aicsm_jax.experiments.studies import (
    init_updates,
    learner_config,
    make_spec,
    rollouts_of,
    run_or_load,
    study_plan,
    success_stats,
)
from aicsm_jax.learners import LearnerConfig as _LearnerConfig

_LEARNER = _LearnerConfig()  # the learners' defaults

SECTIONS = {"random-optima": "5.1.2", "dasilva": "5.1.3"}
# 5.1.2: 1 of 3 random orders succeeded; the fastest after 13 policy updates.
THESIS = {
    "random-optima": {
        "ball_in_cup": {"success_pct": 100.0 / 3.0, "fastest": 13},
    },
    "dasilva": {},
}
THESIS_RUNS = 3  # 5.1.2's random orders (compared as 5.4 does with its 5)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 32  # independent runs (task orders)
    init_updates: int | None = None  # PoWER updates on tau0 (default 6 / 5)
    to_optimum: int = 6  # PoWER updates per task ("to the optimum")
    tasks_learned: int = 8  # tasks learned after the initial one
    rollouts: int = 10  # PoWER rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    gp_steps: int = _LEARNER.gp_steps  # Adam steps per reward-GP fit
    gp_restarts: int = _LEARNER.gp_restarts  # restarts per reward-GP fit
    chunk: int | None = None  # updates per checkpoint (default a divisor in 5..10)


PRESETS = {
    "small": Options(
        seeds=2, init_updates=3, to_optimum=2, tasks_learned=2, rollouts=4, gp_steps=10
    ),
    "budget": Options(seeds=64, to_optimum=3, tasks_learned=5, rollouts=10),
    "full": Options(seeds=32, to_optimum=6, tasks_learned=8, rollouts=10),
}


def n_updates(task, o: Options) -> int:
    """The study's budget: the initial run, then ``to_optimum`` per task."""
    return init_updates(o, task.name) + int(o.to_optimum) * int(o.tasks_learned)


def plan(task, o: Options) -> list:
    """Sequential batches of the one study."""
    return study_plan(
        int(o.seeds), len(task.tau_values), int(o.rollouts), n_updates(task, o)
    )


# ---------------------------------------------------------------- computation
def compute(exp: str, task, o: Options, out: Path, source=None) -> dict:
    """The learner study (run, resumed or loaded)."""
    to_opt, U = int(o.to_optimum), n_updates(task, o)
    if exp == "random-optima":
        cfg = learner_config(
            o,
            task.name,
            learner="random",
            delta=to_opt,
            csm_selection="all",
            n_updates=U,
        )
    else:
        cfg = learner_config(
            o, task.name, learner="dasilva", dasilva_task_updates=to_opt, n_updates=U
        )
    return run_or_load(make_spec(task.name, cfg, o, source=source), out / "study")


# ------------------------------------------------------------------- analysis
def _orders(task, o: Options, res: dict) -> np.ndarray:
    """(S, tasks_learned + 1) the task practised in each block, tau0 first."""
    return task_order(res["task"], init_updates(o, task.name), int(o.to_optimum))


def _modal(orders: np.ndarray) -> np.ndarray:
    """(S,) bool: the seeds that share the most common task order."""
    _, inv, counts = np.unique(orders, axis=0, return_inverse=True, return_counts=True)
    return np.asarray(inv).reshape(-1) == int(np.argmax(counts))


def analyse(task, o: Options, res: dict) -> dict:
    """Updates to success, final skill performance and the task orders."""
    U = n_updates(task, o)
    first = updates_to_success(res["success_rate"])
    orders = _orders(task, o, res)
    sp = np.asarray(res["sp_exp"])
    same = _modal(orders)
    return {
        "n_updates": U,
        "updates_to_success": success_stats(first, U),
        "updates_to_success_per_seed": first,
        "final_sp_mean": float(sp[:, -1].mean()),
        "final_sp_std": float(sp[:, -1].std()),
        "final_success_pct": 100 * float(np.asarray(res["success_rate"])[:, -1].mean()),
        "task_orders_first_seeds": orders[:3],
        "modal_order": orders[np.argmax(same)],
        "modal_order_seeds": int(same.sum()),
        "distinct_orders": int(np.unique(orders, axis=0).shape[0]),
    }


# -------------------------------------------------------------------- figures
def figures(exp: str, task, o: Options, res: dict, n: dict, out: Path) -> dict:
    """Fig. 14 or 15: skill performance over the updates, task blocks marked."""
    init, to_opt = init_updates(o, task.name), int(o.to_optimum)
    sp = np.asarray(res["sp_exp"])
    S = sp.shape[0]
    fig_no = "Fig. 14" if exp == "random-optima" else "Fig. 15"
    fig, ax = subplots(figsize=(7, 4.2))
    x = np.arange(1, sp.shape[1] + 1)
    for i in range(min(3, S)):
        ax.plot(x, sp[i], lw=0.8, alpha=0.7, color=f"C{i}")
    plots.mean_band(ax, sp, f"mean +- 1 std ({S} seeds)", "k", clip=(0.0, 1.0))
    for b in range(int(o.tasks_learned) + 1):
        ax.axvline(init + b * to_opt + 0.5, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("policy updates")
    ax.set_ylabel("skill performance, eq. (32) with eq. (41)")
    what = (
        "random task order"
        if exp == "random-optima"
        else "da Silva et al. (spatio-temporal GP)"
    )
    ax.set_title(f"{fig_no}: {what}, each task {to_opt} updates ({task.name})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return {fig_no: save_figure(fig, out / fig_name(fig_no, "skill_performance"))}


def subset_spread(first: np.ndarray, U: int, k: int = THESIS_RUNS) -> dict | None:
    """What k-seed runs of ours would report: 95 % ranges over random k-subsets.

    Args:
      first: (n,) updates to success per seed (inf: never within U).

    Returns None for n <= k. ``success_pct_range``: the share of a subset's
    seeds that succeed; ``fastest_range``: a subset's fastest success, over
    the subsets with at least one (as the thesis's 3 runs had), None if none.
    """
    n = first.size
    if n <= k:
        return None
    idx = stats.subsets(n, k)
    ok = np.isfinite(first)[idx]
    fastest = np.where(ok, first[idx], np.inf).min(axis=1)[ok.any(axis=1)]
    return {
        "k": k,
        "n_subsets": len(idx),
        "success_pct_range": stats.range95(100 * ok.mean(1)),
        "fastest_range": stats.range95(fastest) if fastest.size else None,
    }


# --------------------------------------------------------------------- claims
def claims(exp: str, task, o: Options, res: dict, n: dict) -> tuple[list, list, str]:
    """5.1.2: success and the fastest run vs the thesis; 5.1.3: same order,
    different outcomes."""
    st, first = n["updates_to_success"], n["updates_to_success_per_seed"]
    sp = np.asarray(res["sp_exp"])
    S = sp.shape[0]
    comps, cls = [], []
    if exp == "random-optima":
        thesis = THESIS[exp].get(task.name, {})
        comps = [
            comparison(
                "runs with a successful CSM on every tau",
                thesis.get("success_pct"),
                st["succeeded_pct"],
                unit="%",
                better="higher",
            ),
            comparison(
                "fastest run: updates to success on every tau",
                thesis.get("fastest"),
                st["min"],
                unit="updates",
                better="lower",
            ),
        ]
        sub = subset_spread(np.asarray(first, float), int(n["n_updates"]))
        if sub is not None:  # the thesis ran 3 orders: compare at its size
            comps += [
                comparison(
                    f"runs with a successful CSM, range of {sub['k']}-seed subsets "
                    "of ours (95 %)",
                    thesis.get("success_pct"),
                    st["succeeded_pct"],
                    sub["success_pct_range"],
                    unit="%",
                ),
                comparison(
                    f"fastest run, range over {sub['k']}-seed subsets of ours with "
                    "a success (95 %)",
                    thesis.get("fastest"),
                    st["min"],
                    sub["fastest_range"],
                    unit="updates",
                ),
            ]
        ok = np.isfinite(first)
        spread = float(np.ptp(first[ok])) if ok.sum() > 1 else None
        cls.append(
            claim(
                "the learning speed depends on the task order (5.1.2)",
                None if spread is None else bool(spread > 0 or ok.mean() < 1),
                f"{st['succeeded_pct']:.0f} % of {S} random orders succeeded; updates "
                f"to success range over {spread} among the successful ones",
            )
        )
    else:
        same = _modal(_orders(task, o, res))
        same_n = int(same.sum())
        sp_same = sp[same, -1]
        cls.append(
            claim(
                "runs with the same task order can end with very different skill "
                "performance (5.1.3)",
                bool(same_n > 1 and np.ptp(sp_same) > 0.1) if same_n > 1 else None,
                f"{same_n} of {S} seeds share the most common task order; "
                f"their final SP ranges {sp_same.min():.3f}..{sp_same.max():.3f}",
            )
        )
    summary = (
        f"{st['succeeded_pct']:.0f} % of {S} seeds succeed on every tau within "
        f"{n['n_updates']} updates; final SP {sp[:, -1].mean():.3f} +- "
        f"{sp[:, -1].std():.3f}; order of seed 0: "
        f"{np.asarray(n['task_orders_first_seeds'])[0].tolist()}"
    )
    return comps, cls, summary


def _studies(res: dict, out: Path) -> dict:
    return {"study": str(out / "study")}


def _run(exp: str):
    """``run`` of random-optima or dasilva (the stages take ``exp`` first)."""
    return staged_run(
        partial(compute, exp),
        analyse,
        partial(figures, exp),
        partial(claims, exp),
        rollouts_of,
        _studies,
    )


RANDOM_OPTIMA, DASILVA = (
    Experiment(
        name=exp,
        section=SECTIONS[exp],
        options=Options,
        presets=PRESETS,
        thesis=THESIS[exp],
        plan=plan,
        run=_run(exp),
        first_task_only=True,
    )
    for exp in ("random-optima", "dasilva")
)
