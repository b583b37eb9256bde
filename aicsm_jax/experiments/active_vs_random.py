"""5.4: Algorithm 2 (active) vs random task order (Figs. 22-23).

Two learner studies on the same seeds; updates to success on every task
parameter (right-censored at the budget: Kaplan-Meier curves, their medians
with intervals and a log-rank test; counted with and without the initial
updates on tau0), the random learner's success rate where the active one
succeeds and at the thesis's update, the spread of 5-seed subsamples (the
thesis's run count), bootstrap intervals, a Mann-Whitney test on the updates
and a permutation test on the skill performance, and how the seeds end (where
each group practised).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from aicsm_jax import study as study_mod
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.active_vs_random_figures import (
    HIGH,
    LEARNERS,
    STUCK,
    figures,
)
from aicsm_jax.experiments.active_vs_random_figures import (
    comparison_figure as comparison_figure,
)
from aicsm_jax.experiments.active_vs_random_figures import (
    outcome_figure as outcome_figure,
)
from aicsm_jax.experiments.common import (
    MIN_SEEDS_FOR_TESTS,
    Experiment,
    ExperimentOptions,
    claim,
    comparison,
    staged_run,
)
from aicsm_jax.experiments.studies import (
    censor,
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

NAME, SECTION = "active-vs-random", "5.4"
THESIS = {
    # active learning succeeds on every task parameter after 20 / 23 updates;
    # random order reaches 75 % / 80 % success at that point.
    "active_updates": {"ball_in_cup": 20, "basketball": 23},
    "random_success_pct": {"ball_in_cup": 75.0, "basketball": 80.0},
}
THESIS_RUNS = 5  # the thesis averages 5 runs per learner


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 128  # seeds per learner
    updates: int = 40  # policy-update budget
    init_updates: int | None = None  # PoWER updates on tau0 (default 6 / 5)
    delta: int = 2  # PoWER updates per selected task (Delta)
    rollouts: int = 10  # PoWER rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    gp_steps: int = _LEARNER.gp_steps  # Adam steps per reward-GP fit
    gp_restarts: int = _LEARNER.gp_restarts  # restarts per reward-GP fit
    chunk: int | None = None  # updates per checkpoint (default a divisor in 5..10)
    report_seeds: tuple[int, ...] = (5,)  # also report the first n seeds (thesis: 5)


PRESETS = {
    "small": Options(
        seeds=3,
        updates=7,
        init_updates=3,
        delta=2,
        rollouts=4,
        gp_steps=10,
        report_seeds=(2,),
    ),
    "budget": Options(seeds=128, updates=30, delta=2, rollouts=10),
    "full": Options(seeds=128, updates=40, delta=2, rollouts=10),
}


def plan(task, o: Options) -> list:
    """Sequential batches of the two studies, run as one program (``compute``):
    each physics call holds both learners' worlds."""
    return study_plan(
        2 * int(o.seeds), len(task.tau_values), int(o.rollouts), int(o.updates)
    )


# ---------------------------------------------------------------- computation
def compute(task, o: Options, out: Path, source: str | None = None) -> dict:
    """The two studies (run, resumed or loaded), keyed by learner.

    Where neither is finished they run as one joint program
    (``StudySpec.learners``): every physics call holds both learners' worlds,
    and each learner's folder is written as its separate study would write it
    (the same spec, fingerprint and results: ``tests/test_learners.py``), so a
    later run, ``--reanalyse`` or another experiment loads them as before.
    """
    specs = {
        name: make_spec(
            task.name,
            learner_config(
                o, task.name, learner=name, delta=int(o.delta), n_updates=int(o.updates)
            ),
            o,
            source=source,
        )
        for name in LEARNERS
    }
    if not any(_complete(out / name) for name in LEARNERS):
        first = specs[LEARNERS[0]]
        joint = dataclasses.replace(
            first, learners=tuple(specs[n].learner for n in LEARNERS)
        )
        started = any((out / n / "config.json").exists() for n in LEARNERS)
        study_mod.run_study(joint, out, resume=started)
    return {name: run_or_load(specs[name], out / name) for name in LEARNERS}


def _complete(folder: Path) -> bool:
    try:
        return bool(study_mod.load_config(folder).get("complete"))
    except study_mod.ResultsError:
        return False


# ------------------------------------------------------------------- analysis
def subsample_spread(
    fa: np.ndarray, sr_rand: np.ndarray, U: int, k: int = THESIS_RUNS
) -> dict | None:
    """What k-seed runs of ours would report: 95 % ranges over random k-subsets.

    Args:
      fa: (n,) the active learner's updates to success (inf: never).
      sr_rand: (n,) random order's success rate (%) at the thesis's update.

    The active median counts "never" as U + 1 (reported as None beyond U).
    """
    n = fa.size
    if n <= k:
        return None
    idx = stats.subsets(n, k)
    med = np.median(censor(fa, U)[idx], axis=1)
    rate = sr_rand[idx].mean(axis=1)
    return {
        "k": k,
        "n_subsamples": len(idx),
        "active_median_range": [None if v > U else v for v in stats.range95(med)],
        "random_rate_at_thesis_update_range_pct": stats.range95(rate),
    }


def compare(
    results: dict, n: int, U: int, n_init: int = 0, task_name: str = ""
) -> dict:
    """The statistics of 5.4 over the first n seeds of both studies."""
    fa = updates_to_success(results["active"]["success_rate"][:n])
    fr = updates_to_success(results["random"]["success_rate"][:n])
    sa, sr_ = success_stats(fa, U), success_stats(fr, U)
    th_u = THESIS["active_updates"].get(task_name)
    sr_th = (
        100 * np.asarray(results["random"]["success_rate"][:n, min(th_u, U) - 1])
        if th_u
        else None
    )
    after_init = {  # updates counted from the end of the initial run on tau0
        k: success_stats(np.maximum(f - n_init, 0.0), U - n_init)
        for k, f in (("active", fa), ("random", fr))
    }
    m = sa["median"]
    at = math.ceil(m) if m is not None else U
    sr_rand = 100 * np.asarray(results["random"]["success_rate"][:n, at - 1])
    sr_act = 100 * np.asarray(results["active"]["success_rate"][:n, at - 1])
    full_rand = 100 * (fr <= at)
    sp_a = np.asarray(results["active"]["sp_exp"][:n, at - 1])
    sp_r = np.asarray(results["random"]["sp_exp"][:n, at - 1])
    return {
        "active": sa,
        "random": sr_,
        "at_update": at,
        "at_update_is_active_median": m is not None,
        "random_success_rate_pct": float(sr_rand.mean()),
        "random_success_rate_ci": stats.bootstrap_ci(sr_rand, np.mean),
        "active_success_rate_pct": float(sr_act.mean()),
        "random_all_success_pct": float(full_rand.mean()),
        "random_all_success_ci": stats.bootstrap_ci(full_rand.astype(float), np.mean),
        "mann_whitney_updates": stats.mann_whitney_u(censor(fa, U), censor(fr, U)),
        "permutation_sp_at_update": stats.permutation_test(sp_a, sp_r),
        "sp_std_over_seeds_mean": {
            k: float(np.asarray(results[k]["sp_exp"][:n]).std(0).mean())
            for k in LEARNERS
        },
        "final_sp": {
            k: [
                float(np.asarray(results[k]["sp_exp"][:n, -1]).mean()),
                float(np.asarray(results[k]["sp_exp"][:n, -1]).std()),
            ]
            for k in results
        },
        "kaplan_meier": {
            "active": stats.kaplan_meier(fa, U),
            "random": stats.kaplan_meier(fr, U),
        },
        "km_median": {
            "active": stats.km_median(fa, U),
            "random": stats.km_median(fr, U),
        },
        "logrank": stats.logrank(fa, fr, U),
        "at_full_success_at_last_update_pct": {
            k: 100
            * float(
                np.mean(np.asarray(results[k]["success_rate"][:n, -1]) >= 1.0 - 1e-6)
            )
            for k in LEARNERS
        },
        "n_init_updates": int(n_init),
        "after_init_updates": after_init,
        "thesis_update": th_u,
        "random_success_rate_at_thesis_update_pct": (
            None if sr_th is None else float(sr_th.mean())
        ),
        "random_success_rate_at_thesis_update_ci": (
            None if sr_th is None else stats.bootstrap_ci(sr_th, np.mean)
        ),
        "subsamples": None if sr_th is None else subsample_spread(fa, sr_th, U),
    }


def outcome_analysis(results: dict, n_init: int) -> dict:
    """How the seeds end: the final success rate per seed, and what each group
    of seeds practised after the initial run (share of updates per tau)."""
    out: dict[str, Any] = {"stuck_below": STUCK, "high_from": HIGH}
    for k, r in results.items():
        sr = np.asarray(r["success_rate"])
        fin = sr[:, -1]
        tasks = np.asarray(r["task"])[:, n_init:]
        grid = np.asarray(r["tau_values"], float)
        groups = {
            "all": np.ones(fin.shape, bool),
            "stuck": fin < STUCK,
            "high": fin >= HIGH,
        }
        practised = {}
        for g, m in groups.items():
            # (n,) practised task parameters, or (n, k) for a vector of k
            t = tasks[m].reshape(-1, *grid.shape[1:])
            share = [
                float(np.mean(np.isclose(t, v).reshape(len(t), -1).all(1)))
                if t.size
                else 0.0
                for v in grid
            ]
            practised[g] = share
        out[k] = {
            "final_success_quantiles": {
                str(q): float(np.quantile(fin, q)) for q in (0.1, 0.25, 0.5, 0.75, 0.9)
            },
            "final_success_per_seed": fin.tolist(),
            "stuck_pct": 100 * float(np.mean(groups["stuck"])),
            "high_pct": 100 * float(np.mean(groups["high"])),
            "stuck_best_success_mean": float(sr[groups["stuck"]].max(1).mean())
            if groups["stuck"].any()
            else None,
            "practised_share": practised,
            "tau_values": grid.tolist(),
        }
    return out


def analyse(task, o: Options, results: dict) -> dict:
    """The statistics for every reported seed count, and the outcomes."""
    S, U = int(o.seeds), int(o.updates)
    subsets = sorted({int(n) for n in o.report_seeds if 1 <= int(n) < S} | {S})
    n_init = init_updates(o, task.name)
    return {
        "by_seed_count": {
            str(n): compare(results, n, U, int(n_init), task.name) for n in subsets
        },
        "n_updates": U,
        "outcomes": outcome_analysis(results, int(n_init)),
    }


# --------------------------------------------------------------------- claims
def claims(task, o: Options, results: dict, n: dict) -> tuple[list, list, str]:
    """The thesis's numbers per seed count; faster, and with less variance?"""
    S = int(o.seeds)
    th_u = THESIS["active_updates"].get(task.name)
    th_r = THESIS["random_success_pct"].get(task.name)
    big = n["by_seed_count"][str(S)]
    comps = _comparisons(n, S, th_u, th_r)
    cls = _claims(big, S, int(o.updates))
    mw = big["mann_whitney_updates"]
    summary = (
        f"active: median {big['active']['median']} updates to success on every tau "
        f"(thesis {th_u}), {big['active']['succeeded_pct']:.0f} % of seeds; random at "
        f"update {big['at_update']}: {big['random_success_rate_pct']:.0f} % of tau "
        f"(thesis {th_r}); Mann-Whitney p = {mw['p']:.3g}"
    )
    return comps, cls, summary


def _comparisons(n: dict, S: int, th_u, th_r) -> list:
    """Thesis-vs-ours rows: per seed count, and the spread of the thesis's run
    count among subsamples of our ``S`` seeds."""
    comps = []
    for k, b in n["by_seed_count"].items():
        comps += [
            comparison(
                f"active: median updates to success on every tau ({k} seeds)",
                th_u,
                b["active"]["median"],
                b["active"]["median_ci"],
                "updates",
                "lower",
            ),
            comparison(
                f"random: success rate over tau at update {b['at_update']} ({k} seeds)"
                + (
                    ""
                    if b["at_update_is_active_median"]
                    else "; active never succeeded, so this is the last update"
                ),
                th_r,
                b["random_success_rate_pct"],
                b["random_success_rate_ci"],
                "%",
                "neutral",
            ),
        ]
    big = n["by_seed_count"][str(S)]
    sub = big.get("subsamples")
    if sub:  # could a 5-run study of ours have reported the thesis's numbers?
        comps += [
            comparison(
                f"active: median updates to success, range of {sub['k']}-seed "
                f"subsamples of our {S} seeds (95 %)",
                th_u,
                big["active"]["median"],
                sub["active_median_range"],
                "updates",
                "lower",
            ),
            comparison(
                f"random: success rate over tau at the thesis's update "
                f"{big['thesis_update']}, range of {sub['k']}-seed subsamples (95 %)",
                th_r,
                big["random_success_rate_at_thesis_update_pct"],
                sub["random_rate_at_thesis_update_range_pct"],
                "%",
                "neutral",
            ),
        ]
    return comps


def _claims(big: dict, S: int, U: int) -> list:
    """5.4's three claims judged on all ``S`` seeds (undecided below
    ``MIN_SEEDS_FOR_TESTS``); ``U`` is the update budget."""
    mw, perm = big["mann_whitney_updates"], big["permutation_sp_at_update"]
    lr, kmm = big["logrank"], big["km_median"]
    km_a, km_r = big["kaplan_meier"]["active"], big["kaplan_meier"]["random"]
    faster = mw["p"] < 0.05 and mw["p_x_greater"] < 0.5  # fewer updates to success
    sp_worse = perm["p"] < 0.05 and perm["stat"] < 0  # lower SP at that update
    std = big["sp_std_over_seeds_mean"]
    return [
        claim(
            "active learning learns faster on average (5.4)",
            # Mixed evidence (significantly faster to full success, but
            # significantly lower skill performance) is undecided, not support.
            None if S < MIN_SEEDS_FOR_TESTS or (faster and sp_worse) else bool(faster),
            f"Mann-Whitney on updates to success, {S} seeds per learner: "
            f"P(active > random) = {mw['p_x_greater']:.2f}, "
            f"p = {mw['p']:.3g}; SP at update "
            f"{big['at_update']}: active - random = "
            f"{perm['stat']:.3f} "
            f"(permutation p = {perm['p']:.3g})",
        ),
        claim(
            "active learning succeeds on every tau earlier than random order "
            "(5.4; judged as: log-rank p < 0.01 and active's Kaplan-Meier "
            "curve at or above random's at every update)",
            None
            if S < MIN_SEEDS_FOR_TESTS
            else bool(lr["p"] < 0.01 and _km_earlier(km_a, km_r, U)),
            f"log-rank p = {lr['p']:.3g} over {S} seeds per learner; "
            f"Kaplan-Meier median: active {kmm['active']['median']} "
            f"(95 % CI {kmm['active']['ci']}), random {kmm['random']['median']} "
            f"(95 % CI {kmm['random']['ci']}); 'None' is beyond the budget; "
            + _km_behind_text(km_a, km_r, U),
        ),
        claim(
            "active learning has smaller variance over runs (5.4)",
            None if S < MIN_SEEDS_FOR_TESTS else bool(std["active"] < std["random"]),
            f"std of SP over seeds, averaged over updates: active "
            f"{std['active']:.3f}, random {std['random']:.3f}",
        ),
    ]


def _km_step(km: dict, t: float) -> float:
    """Kaplan-Meier survival at update t (1 before the first success)."""
    s = 1.0
    for ti, si in zip(km["t"], km["survival"], strict=True):
        if ti <= t:
            s = si
    return s


def _km_behind(km_a: dict, km_r: dict, U: int) -> list[int]:
    """Updates at which fewer active seeds than random ones have succeeded."""
    return [t for t in range(1, U + 1) if _km_step(km_a, t) > _km_step(km_r, t) + 1e-12]


def _km_earlier(km_a: dict, km_r: dict, U: int) -> bool:
    """Active's survival is at or below random's at every update, and below at
    some update: it succeeds earlier, not only differently."""
    return not _km_behind(km_a, km_r, U) and any(
        _km_step(km_a, t) < _km_step(km_r, t) for t in range(1, U + 1)
    )


def _km_behind_text(km_a: dict, km_r: dict, U: int) -> str:
    behind = _km_behind(km_a, km_r, U)
    if not behind:
        return "active's curve is never below random's"
    return (
        "active's curve is below random's at update"
        + ("s " if len(behind) > 1 else " ")
        + ", ".join(str(t) for t in behind)
    )


def _rollouts(results: dict) -> int:
    return sum(rollouts_of(r) for r in results.values())


def _studies(results: dict, out: Path) -> dict:
    return {k: str(out / k) for k in results}


EXPERIMENT = Experiment(
    name=NAME,
    section=SECTION,
    options=Options,
    presets=PRESETS,
    thesis=THESIS,
    plan=plan,
    run=staged_run(compute, analyse, figures, claims, _rollouts, _studies),
    reanalysable=("report_seeds",),
    vector_tau=True,
)
