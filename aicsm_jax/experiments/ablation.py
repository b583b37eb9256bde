"""Ablation: the thesis's hand-made choices, each varied alone from Algorithm 2's.

Every variant is a learner study with ``LearnerConfig`` fields changed; the
reference is the active learner as configured by default ("default"), which is
active-vs-random's active study when that one has the same settings (and the
"random" variant its random study).

The policy search: ``search=NAME`` runs the active learner with the evolution
strategy NAME instead of PoWER, ``random+search=NAME`` the random order; each
is compared with the reference and with its PoWER counterpart ("default" or
"random", run with it).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from aicsm_jax import policy_search
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    MIN_SEEDS_FOR_TESTS,
    Experiment,
    ExperimentError,
    ExperimentOptions,
    claim,
    save_figure,
    staged_run,
    subplots,
)
from aicsm_jax.experiments.studies import (
    censor,
    learner_config,
    make_spec,
    rollouts_of,
    run_or_load,
    study_plan,
    success_stats,
)
from aicsm_jax.io import path_component
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.learners import LearnerConfig as _LearnerConfig

_LEARNER = _LearnerConfig()  # the learners' defaults

NAME, SECTION = "ablation", "5.4 / 6"
# Summary (6): fitting the CSM on the most recent sample of each of three
# regions worked better than on all samples.
THESIS: dict = {}
# The reference variant: Algorithm 2 with the defaults of ``LearnerConfig``.
BASELINE = "baseline"
VARIANTS = {
    BASELINE: {},
    "selection=all": {"csm_selection": "all"},
    "eisp=candidate": {"eisp_variant": "candidate"},
    "delta=1": {"delta": 1},
    "delta=4": {"delta": 4},
    "c_d=-0.01": {"c_d": -0.01},
    "c_d=-1": {"c_d": -1.0},
    "lr=eq45": {"lr_model": "exponential_c0"},
    "random": {"learner": "random"},
    # PoWER's importance sampler at its earlier default (best 10, not 3)
    "n_best=10": {"n_best": 10},
}
# The policy search (aicsm_jax.policy_search): each evolution strategy with the
# active learner and with random order.
for _es in policy_search.ES_NAMES:
    VARIANTS[f"search={_es}"] = {"policy_search": _es}
    VARIANTS[f"random+search={_es}"] = {"learner": "random", "policy_search": _es}


def counterpart(v: str) -> str | None:
    """The PoWER variant of a ``search=`` variant (same settings), else None."""
    kw = dict(VARIANTS[v])
    if kw.pop("policy_search", "power") == "power":
        return None
    return next(u for u, ukw in VARIANTS.items() if ukw == kw)


def describe(learner: dict) -> str:
    """The choices the ablation varies, as a study's learner spec has them."""
    cfg = LearnerConfig(
        **{k: learner[k] for k in ("learner", "csm_selection") if k in learner}
    )
    lr = {"exponential": "eq. (34)", "exponential_c0": "eq. (45)"}.get(
        learner["lr_model"], learner["lr_model"]
    )
    search = learner.get("policy_search", "power")
    if search == "power":
        search = f"PoWER best {learner['n_best']}" if "n_best" in learner else "PoWER"
    return (
        f"CSM on {cfg.selection}, eq. (38) {learner['eisp_variant'].replace('_', ' ')}"
        f", Delta = {learner['delta']}, c_d = {learner['c_d']:g}, learning rate {lr}"
        f", {search}"
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 64  # seeds per variant
    updates: int = 40  # policy-update budget
    init_updates: int | None = None  # PoWER updates on tau0 (default 6 / 5)
    delta: int = 2  # PoWER updates per selected task (Delta) of the reference
    rollouts: int = 10  # PoWER rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    gp_steps: int = _LEARNER.gp_steps  # Adam steps per reward-GP fit
    gp_restarts: int = _LEARNER.gp_restarts  # restarts per reward-GP fit
    chunk: int | None = None  # updates per checkpoint (default a divisor in 5..10)
    variants: tuple[str, ...] = tuple(VARIANTS)  # which variants to run


PRESETS = {
    "small": Options(
        seeds=3,
        updates=7,
        init_updates=3,
        delta=2,
        rollouts=4,
        gp_steps=10,
        variants=(BASELINE, "delta=1"),
    ),
    "budget": Options(
        seeds=128,
        updates=30,
        delta=2,
        rollouts=10,
        variants=(BASELINE, "selection=all"),
    ),
    "full": Options(seeds=64, updates=40, delta=2, rollouts=10),
}


def variants(o: Options) -> list[str]:
    """The variants to run, the reference first and each ``search=`` variant's
    PoWER counterpart before it.

    Raises:
      ExperimentError: a name that is no variant.
    """
    vs = list(o.variants)
    bad = [v for v in vs if v not in VARIANTS]
    if bad:
        raise ExperimentError(f"unknown variants {bad}; choose from {list(VARIANTS)}")
    out = [BASELINE]
    for v in vs:
        u = counterpart(v)
        out += [x for x in (u, v) if x is not None and x not in out]
    return out


def plan(task, o: Options) -> list:
    """Sequential batches of every variant's study (the reference first)."""
    n = len(variants(o))
    one = study_plan(
        int(o.seeds), len(task.tau_values), int(o.rollouts), int(o.updates)
    )
    return n * one


def folder(out: Path, v: str) -> Path:
    return out / v.replace("=", "_")


# ---------------------------------------------------------------- computation
def compute(task, o: Options, out: Path, source: str | None = None) -> dict:
    """Every variant's study (run, resumed, loaded or reused), keyed by name."""
    avr = out.parent.parent / "active-vs-random" / path_component(task.name)
    reuse = {BASELINE: [avr / "active"], "random": [avr / "random"]}
    res = {}
    for v in variants(o):
        kw = {"learner": "active", "delta": int(o.delta), "n_updates": int(o.updates)}
        kw.update(VARIANTS[v])
        cfg = learner_config(o, task.name, **kw)
        spec = make_spec(task.name, cfg, o, source=source)
        res[v] = run_or_load(spec, folder(out, v), reuse.get(v, []))
    return res


# ------------------------------------------------------------------- analysis
def analyse(task, o: Options, res: dict) -> dict:
    """Per variant: updates to success, final SP, and tests against the reference."""
    U = int(o.updates)
    base_first = updates_to_success(res[BASELINE]["success_rate"])
    base_sp = np.asarray(res[BASELINE]["sp_exp"])[:, -1]
    rows = {}
    for v in res:
        first = updates_to_success(res[v]["success_rate"])
        sp = np.asarray(res[v]["sp_exp"])[:, -1]
        row = {
            "updates_to_success": success_stats(first, U),
            "final_sp_mean": float(sp.mean()),
            "final_sp_std": float(sp.std()),
            "final_sp_ci": stats.bootstrap_ci(sp, np.mean),
            "final_success_pct": 100
            * float(np.asarray(res[v]["success_rate"])[:, -1].mean()),
        }
        if v != BASELINE:
            row["logrank_vs_baseline"] = stats.logrank(first, base_first, U)
            row["mann_whitney_vs_baseline"] = stats.mann_whitney_u(
                censor(first, U), censor(base_first, U)
            )
            row["permutation_final_sp_vs_baseline"] = stats.permutation_test(
                sp, base_sp
            )
        u = counterpart(v)
        if u is not None:  # the same learner with PoWER
            first_u = updates_to_success(res[u]["success_rate"])
            sp_u = np.asarray(res[u]["sp_exp"])[:, -1]
            row["vs_power"] = {
                "variant": u,
                "logrank": stats.logrank(first, first_u, U),
                "mann_whitney": stats.mann_whitney_u(
                    censor(first, U), censor(first_u, U)
                ),
                "permutation_final_sp": stats.permutation_test(sp, sp_u),
            }
        rows[v] = row
    return {"variants": rows, "n_updates": U, "n_seeds": int(o.seeds)}


# -------------------------------------------------------------------- figures
def label(v: str, hist: dict) -> str:
    """A variant's name as figures show it; the reference by what its study ran."""
    if v != BASELINE:
        return v
    return f"reference: {describe(hist['meta']['spec']['learner'])}"


def figures(task, o: Options, res: dict, n: dict, out: Path) -> dict:
    """Mean skill performance per variant, and updates to success per seed."""
    U, vs = int(o.updates), list(res)
    fig, (ax1, ax2) = subplots(1, 2, figsize=(12, 4.4))
    for i, v in enumerate(vs):
        y = np.asarray(res[v]["sp_exp"])
        x = np.arange(1, y.shape[1] + 1)
        lw = 2 if v == BASELINE else 1.2
        ax1.plot(x, y.mean(0), color=f"C{i}", lw=lw, label=label(v, res[v]))
        f = censor(updates_to_success(res[v]["success_rate"]), U)
        jitter = np.random.default_rng(i).uniform(-0.2, 0.2, f.size)
        ax2.plot(np.full(f.size, i) + jitter, f, ".", color=f"C{i}", alpha=0.5)
        ax2.plot([i - 0.3, i + 0.3], [np.median(f)] * 2, "k-", lw=2)
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("mean skill performance, eq. (41)")
    ax1.set_title(f"Ablation of Algorithm 2's choices ({task.name})")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    ax2.axhline(U + 1, color="0.6", ls=":", lw=1)
    ax2.set_ylim(0, U + 2)
    ax2.text(len(vs) - 0.5, U + 1, "never", ha="right", va="bottom", fontsize=8)
    ticks = ["default" if v == BASELINE else v for v in vs]
    ax2.set_xticks(range(len(vs)), ticks, rotation=30, ha="right", fontsize=8)
    ax2.set_ylabel("updates to success on every tau (per seed)")
    ax2.set_title("per seed (dots) and median (bar)")
    ax2.grid(alpha=0.3, axis="y")
    return {"ablation": save_figure(fig, out / "ablation.png")}


# --------------------------------------------------------------------- claims
def claims(task, o: Options, res: dict, n: dict) -> tuple[list, list, str]:
    """The summary's claim on the CSM's selection, where that variant ran."""
    rows, cls = n["variants"], []
    if "selection=all" in rows:
        a, b = rows[BASELINE], rows["selection=all"]
        cls.append(
            claim(
                "fitting the CSM on the most recent sample of each of three regions "
                "works better than on all samples (6)",
                None
                if int(o.seeds) < MIN_SEEDS_FOR_TESTS
                else bool(a["final_sp_mean"] > b["final_sp_mean"]),
                f"final SP regions {a['final_sp_mean']:.3f} vs all "
                f"{b['final_sp_mean']:.3f} (permutation p = "
                f"{b['permutation_final_sp_vs_baseline']['p']:.3g}); median updates "
                f"to success {a['updates_to_success']['median']} vs "
                f"{b['updates_to_success']['median']}",
            )
        )
    summary = "; ".join(
        f"{v}: median {r['updates_to_success']['median']} updates, final SP "
        f"{r['final_sp_mean']:.3f}"
        for v, r in rows.items()
    )
    return [], cls, summary


def _rollouts(res: dict) -> int:
    return sum(rollouts_of(r) for r in res.values() if "reused_from" not in r)


def _studies(res: dict, out: Path) -> dict:
    return {v: r.get("reused_from", str(folder(out, v))) for v, r in res.items()}


EXPERIMENT = Experiment(
    name=NAME,
    section=SECTION,
    options=Options,
    presets=PRESETS,
    thesis=THESIS,
    plan=plan,
    run=staged_run(compute, analyse, figures, claims, _rollouts, _studies),
    first_task_only=True,
    reanalysable=("variants",),
    docs={"variants": f"subset of {list(VARIANTS)}"},
)
