"""Beyond the thesis: the choice study's combinations, runs, table and rule.

docs/design.md, "Beyond the thesis: candidates and the choice rule": factors of
``LearnerConfig`` overrides combined, each combination run as a learner (those
differing only in ``learners.JOINT_FIELDS`` in one joint program) on seed
blocks, and the rule that picks a preset from the pooled table.
``scripts/choose_learner.py`` drives it through ``choice_stages``; the
ablation's options (``ablation.Options``) size its studies.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np

from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.ablation import Options
from aicsm_jax.experiments.studies import (
    censor,
    learner_config,
    make_spec,
    study_plan,
)
from aicsm_jax.io import path_component
from aicsm_jax.learners import LearnerConfig

_LEARNER = LearnerConfig()  # the learners' defaults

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
    ranges = [range(len(FACTORS[f])) if f in factors else [0] for f in FACTORS]
    return list(itertools.product(*ranges))


def combo_name(levels: tuple[int, ...]) -> str:
    """``"thesis"``, or the changed levels joined by ``+``."""
    parts = [FACTORS[f][i][0] for f, i in zip(FACTORS, levels, strict=False) if i]
    return "+".join(parts) or THESIS_COMBO


def combo_overrides(levels: tuple[int, ...], task_name: str) -> dict:
    """The ``LearnerConfig`` overrides of a combination on ``task_name``."""
    kw: dict = {}
    for f, i in zip(FACTORS, levels, strict=False):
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
    for names, d in zip(members.values(), dirs, strict=False):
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
