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
import math
from pathlib import Path

import numpy as np

from aicsm_jax import policy_search
from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    MIN_SEEDS_FOR_TESTS,
    Experiment,
    ExperimentError,
    TaskOptions,
    claim,
    plt,
    save_figure,
    staged_run,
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
class Options(TaskOptions):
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
def compute(task, o: Options, out: Path) -> dict:
    """Every variant's study (run, resumed, loaded or reused), keyed by name."""
    avr = out.parent.parent / "active-vs-random" / path_component(task.name)
    reuse = {BASELINE: [avr / "active"], "random": [avr / "random"]}
    res = {}
    for v in variants(o):
        kw = {"learner": "active", "delta": int(o.delta), "n_updates": int(o.updates)}
        kw.update(VARIANTS[v])
        cfg = learner_config(o, task.name, **kw)
        res[v] = run_or_load(
            make_spec(task.name, cfg, o), folder(out, v), reuse.get(v, [])
        )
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
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.4))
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
)


# ------------------------------------- beyond the thesis: the choice study
# docs/design.md, "Beyond the thesis: candidates and the choice rule". Each
# factor's levels, the thesis's first; a level is LearnerConfig overrides, or
# None for the policy search chosen per task (SEARCH_PER_TASK).
SEARCH_PER_TASK = {"ball_in_cup": "sep_cma_es"}  # every other task: PoWER
FACTORS: dict[str, tuple[tuple[str, dict | None], ...]] = {
    "A": (("c_d=-0.1", {}), ("c_d=-0.01", {"c_d": -0.01})),
    "B": (("search=power", {}), ("search=per_task", None)),
    "C": (
        ("fix=none", {}),
        ("streak=3", {"max_region_streak": 3}),
        ("bonus=0.5", {"explore_bonus": 0.5}),
    ),
    "D": (("lr=once", {}), ("lr=refit", {"lr_refit": True})),
    "E": (("parallel=1", {}), ("parallel=2", {"n_parallel": 2})),
}
THESIS_COMBO = "thesis"
CHOICE_BLOCKS = (0, 1000, 2000, 3000)  # base seeds of the choice's seed blocks


def combos(factors=tuple(FACTORS)) -> list[tuple[int, ...]]:
    """Level indices of every combination of ``factors`` (the others at the
    thesis's level), in the table's order: A before B ..., first level first."""
    import itertools

    ranges = [range(len(FACTORS[f])) if f in factors else [0] for f in FACTORS]
    return list(itertools.product(*ranges))


def combo_name(levels: tuple[int, ...]) -> str:
    """``"thesis"``, or the changed levels joined by ``+``."""
    parts = [FACTORS[f][i][0] for f, i in zip(FACTORS, levels) if i]
    return "+".join(parts) or THESIS_COMBO


def combo_overrides(levels: tuple[int, ...], task_name: str) -> dict:
    """The ``LearnerConfig`` overrides of a combination on ``task_name``."""
    kw: dict = {}
    for f, i in zip(FACTORS, levels):
        over = FACTORS[f][i][1]
        if over is None:  # the policy search chosen per task
            over = {"policy_search": SEARCH_PER_TASK.get(task_name, "power")}
        kw.update(over)
    return {k: v for k, v in kw.items() if getattr(_LEARNER, k) != v}


def choice_groups(task_name: str, levels_list: list) -> dict:
    """Combinations grouped into joint programs: those whose overrides differ
    only in ``learners.JOINT_FIELDS`` share one. Combinations whose overrides
    are equal on this task (B on a PoWER task) are one run.

    Returns:
      {group name: {overrides: [combo names]}} with the overrides as sorted
      tuples of items, in the table's order.
    """
    return joint_groups(
        [(combo_name(lv), combo_overrides(lv, task_name)) for lv in levels_list]
    )


def joint_groups(named: list) -> dict:
    """Learners ``[(name, LearnerConfig overrides)]`` grouped as ``choice_groups``
    groups them: one joint program per schedule, one run per distinct overrides."""
    from aicsm_jax.learners import JOINT_FIELDS

    groups: dict = {}
    for name, kw in named:
        sched = {k: v for k, v in kw.items() if k not in JOINT_FIELDS}
        g = "+".join(f"{k}={v}" for k, v in sorted(sched.items())) or "schedule"
        groups.setdefault(g, {}).setdefault(tuple(sorted(kw.items())), []).append(name)
    return groups


def choice_runs(task, o: Options, blocks, levels_list, out: Path) -> dict:
    """Every combination's histories on ``task`` over the seed blocks.

    Each group of ``choice_groups`` is one joint study per block in
    ``out/<task>/seed<block>/<group>/`` (a finished one is loaded). Returns
    {combo name: {"success_rate": (S, U), "sp_exp": (S, U), "rollouts": ...}}
    with the blocks' seeds stacked in order.
    """
    got: dict = {}
    for g, members in choice_groups(task.name, levels_list).items():
        for block in blocks:
            res = group_runs(task.name, o, block, members, out, g)[0]
            for name, r in res.items():
                for k, v in r.items():
                    got.setdefault(name, {}).setdefault(k, []).append(v)
    return {
        n: {k: np.concatenate(v, axis=0) for k, v in d.items()} for n, d in got.items()
    }


def group_spec(task_name: str, o: Options, block: int, members: dict):
    """The study spec of one group of ``joint_groups`` on seed block ``block``
    (a joint spec where the group has more than one learner)."""
    base = {"learner": "active", "delta": int(o.delta), "n_updates": int(o.updates)}
    cfgs = [learner_config(o, task_name, **{**base, **dict(kw)}) for kw in members]
    spec = make_spec(task_name, cfgs[0], dataclasses.replace(o, seed=int(block)))
    if len(cfgs) > 1:
        spec = dataclasses.replace(spec, learners=tuple(cfgs))
    return spec


def group_runs(
    task_name: str,
    o: Options,
    block: int,
    members: dict,
    out: Path,
    group: str,
    progress="bar",
) -> tuple[dict, list]:
    """Runs, resumes or loads one group's joint study on one seed block, in
    ``out/<task>/seed<block>/<group>/``.

    Returns:
      ({learner name: {"success_rate": (S, U), "sp_exp": (S, U), "rollouts"}},
      [the fingerprint of each learner folder's study]).
    """
    from aicsm_jax import study as study_mod
    from aicsm_jax.spec import fingerprint

    spec = group_spec(task_name, o, block, members)
    folder_g = out / path_component(task_name) / f"seed{block}"
    folder_g = folder_g / group.replace("=", "_")
    parts = list(spec.parts()) if spec.learners else [None]
    dirs = [folder_g if p is None else folder_g / p for p in parts]
    done = all(
        (d / "config.json").exists() and study_mod.load_config(d).get("complete")
        for d in dirs
    )
    want = [
        fingerprint(s) for s in (spec.parts() if spec.learners else {0: spec}).values()
    ]
    if done and [study_mod.load_config(d)["fingerprint"] for d in dirs] != want:
        raise study_mod.ResultsError(
            f"{folder_g} holds finished studies of another spec; give another --out"
        )
    if not done:
        resume = any((d / "config.json").exists() for d in dirs)
        study_mod.run_study(spec, folder_g, resume=resume, progress=progress)
    got, fps = {}, []
    for names, d in zip(members.values(), dirs):
        res = study_mod.load_results(d)
        fps.append(study_mod.load_config(d)["fingerprint"])
        for name in names:
            got[name] = {
                k: np.asarray(res[k]) for k in ("success_rate", "sp_exp", "rollouts")
            }
    return got, fps


def choice_table(results: dict, n_updates: int) -> dict:
    """``outcome_table`` of histories ``{task: choice_runs(...)}``."""
    return outcome_table(
        {t: {n: outcomes(r) for n, r in res.items()} for t, res in results.items()},
        n_updates,
    )


def outcomes(r: dict) -> dict:
    """What the rule reads of a learner's histories, per seed: updates to
    success (inf: never) and final SP; and, for reading, the rollouts made by
    the update of success (inf: never) where the histories count them."""
    first = updates_to_success(r["success_rate"])
    out = {"updates_to_success": first, "final_sp": np.asarray(r["sp_exp"])[:, -1]}
    if "rollouts" in r:
        roll = np.asarray(r["rollouts"], float)
        at = np.where(np.isfinite(first), first, 1).astype(int) - 1
        got = roll[np.arange(roll.shape[0]), at]
        out["rollouts_to_success"] = np.where(np.isfinite(first), got, np.inf)
    return out


def outcome_table(data: dict, n_updates: int) -> dict:
    """Per combination: per-task statistics against the thesis's learner and
    the pooled score of the rule (docs/design.md).

    Args:
      data: {task name: {combo name: outcomes(...)}}; every task has the same
        combos, the thesis's among them.
      n_updates: the update budget (censoring point).
    """
    U = int(n_updates)
    tasks = list(data)
    names = list(data[tasks[0]])
    rows = {}
    for name in names:
        row: dict = {"tasks": {}}
        firsts, eligible = [], True
        for t in tasks:
            r, base = data[t][name], data[t][THESIS_COMBO]
            first = np.asarray(r["updates_to_success"], float)
            first_b = np.asarray(base["updates_to_success"], float)
            sp = np.asarray(r["final_sp"], float)
            sp_b = np.asarray(base["final_sp"], float)
            perm = stats.permutation_test(sp, sp_b)
            lower = bool(sp.mean() < sp_b.mean() and perm["p"] <= 0.05)
            eligible &= not lower
            firsts.append(first)
            row["tasks"][t] = {
                "km": stats.km_median(first, U),
                "success_by_last_pct": 100.0 * float(np.isfinite(first).mean()),
                "logrank_vs_thesis": stats.logrank(first, first_b, U),
                "final_sp_mean": float(sp.mean()),
                "permutation_final_sp_vs_thesis": perm,
                "final_sp_lower": lower,
            }
        pooled = np.concatenate(firsts)
        med = stats.km_median(pooled, U)["median"]
        row.update(
            pooled_km_median=med,
            pooled_censored_mean=float(censor(pooled, U).mean()),
            eligible=bool(eligible),
            n_changed=0 if name == THESIS_COMBO else name.count("+") + 1,
        )
        rows[name] = row
    return {"rows": rows, "n_updates": U, "tasks": tasks}


def choose(table: dict) -> dict:
    """The rule of docs/design.md applied to ``choice_table``'s rows.

    Returns:
      {"winner": name, "preset": name or None (None: no preset is chosen),
      "why": one sentence}.
    """
    rows = table["rows"]
    order = list(rows)

    def key(n):
        m = rows[n]["pooled_km_median"]
        return (
            math.inf if m is None else m,
            rows[n]["pooled_censored_mean"],
            rows[n]["n_changed"],
            order.index(n),
        )

    eligible = [n for n in order if rows[n]["eligible"]]
    win = min(eligible, key=key)
    base = key(THESIS_COMBO)[0]
    score = key(win)[0]
    preset = None if win == THESIS_COMBO or not score < base else win
    why = (
        f"{win}: pooled KM median {score:g} vs the thesis's {base:g} among "
        f"{len(eligible)} eligible of {len(order)}"
        + ("" if preset else "; no preset: not lower than the thesis's learner")
    )
    return {"winner": win, "preset": preset, "why": why}


def choice_markdown(table: dict, decision: dict) -> str:
    """The choice table as Markdown (one row per combination)."""

    def f(v):
        return "never" if v is None else f"{v:g}"

    tasks = table["tasks"]
    head = ["combination", "pooled KM median", "pooled mean (never = U+1)"]
    for t in tasks:
        head += [f"{t} KM median", f"{t} % by U", f"{t} log-rank p", f"{t} final SP"]
    head += ["eligible"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n, r in table["rows"].items():
        cells = [n, f(r["pooled_km_median"]), f"{r['pooled_censored_mean']:.2f}"]
        for t in tasks:
            x = r["tasks"][t]
            cells += [
                f(x["km"]["median"]),
                f"{x['success_by_last_pct']:.0f}",
                f"{x['logrank_vs_thesis']['p']:.2g}",
                f"{x['final_sp_mean']:.3f}"
                + (" (lower)" if x["final_sp_lower"] else ""),
            ]
        cells.append("yes" if r["eligible"] else "no")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Winner by the rule: {decision['why']}."]
    return "\n".join(lines) + "\n"


def choice_plan(tasks, o: Options, blocks, levels_list) -> dict:
    """Runs, joint programs and sequential batches of the choice study."""
    runs, programs, seq = 0, 0, {}
    for task in tasks:
        seq[task.name] = []
        for members in choice_groups(task.name, levels_list).values():
            L = len(members)
            for _ in blocks:
                runs += L * int(o.seeds)
                programs += 1
                seq[task.name] += study_plan(
                    L * int(o.seeds),
                    len(task.tau_values),
                    int(o.rollouts),
                    int(o.updates),
                )
    return {"runs": runs, "programs": programs, "batches": seq}
