"""The learner choice in two stages and its confirmation, in steps that fit a
GPU call.

docs/design.md, "Beyond the thesis: candidates and the choice rule", and its
amendment of 2026-12-22: stage 1 screens the thesis's learner and each factor
alone on seed blocks 0 and 1000; stage 2 runs the thesis's learner, each
passing factor and their combination on blocks 2000 and 3000; the
confirmation runs the preset once on block 6000. The candidates, the joint
programs and the rule are ``choice_study``'s (``FACTORS``,
``joint_groups``, ``outcome_table``, ``choose``); this module adds the stages'
learners, their split into steps by the measured GPU rate, and the summaries
a step writes and the rule reads.

A *program* is one joint study (one group of ``choice_study.joint_groups``) on
one task and seed block; a *step* is a run of consecutive programs whose estimated
time stays within ``STEP_BUDGET_S``. A step's summary holds, per learner,
task and block, the updates to success and the final SP of every seed: all
that the rule reads.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np

from aicsm_jax.experiments import ablation, choice_study
from aicsm_jax.experiments.common import ExperimentError
from aicsm_jax.io import finite_or_none
from aicsm_jax.spec import fingerprint

FORMAT = "aicsm_jax choice-stage summary"
FORMAT_VERSION = 1
TASKS = ("ball_in_cup", "basketball")
STAGE_BLOCKS = {1: (0, 1000), 2: (2000, 3000)}
CONFIRM_BLOCK = 6000
# The confirmation's third task (design.md): fewer seeds, a longer budget.
CONFIRM_EXTRA = {"basketball2d": {"seeds": 32, "updates": 60}}
CONFIRM_LEARNERS = ("chosen", "thesis", "random")
# The one physics of every stage and the confirmation (the amendment): MJX-JAX
# with the scenes' own solver settings, worlds batched by vmap.
PHYSICS = {"backend": "mjx", "impl": "jax", "physics": "default", "batch_mode": "vmap"}

# The measured H200 rate of MJX-JAX (physics default, vmap, 40 updates, the
# wall time of a whole study, compilation included): ball-in-a-cup's active
# and random learners as one joint program at 32 and 1,024 seeds each (64
# and 2,048 runs: 132.9 s and 395.0 s), and the GPU replication of 5.4, 256
# seeds per learner (512 runs: 199.2 s on ball-in-a-cup, 236.6 s on
# basketball). Between the points the time is interpolated; below 64 runs it
# is 64 runs' (the GPU is latency-bound there); beyond 2,048 it grows by the
# last slope. Basketball is ball-in-a-cup's curve times 236.6 / 199.2; tasks
# not measured (basketball2d, the toy task) take basketball's.
H200_RUNS_S = ((64, 132.9), (512, 199.2), (2048, 395.0))
H200_TASK_FACTOR = {"ball_in_cup": 1.0}
H200_OTHER_FACTOR = 236.6 / 199.2
H200_COMPILE_S = 40.6  # the measured compilation of the first chunk (largest)
RATE_NOTE = (
    "H200 rate of MJX-JAX measured for whole studies, compilation included "
    "(ball-in-a-cup 64 runs 132.9 s, 512 runs 199.2 s, 2,048 runs 395.0 s; "
    "basketball 512 runs 236.6 s)"
)
# A step's estimate stays within 7 minutes, 2 below the 9 a step must end in:
# room for the process start and for a candidate slower per run than the
# active and random learners the rate was measured on.
STEP_BUDGET_S = 420.0
STEP_LIMIT_S = 540.0


class SummaryError(ValueError):
    """Summaries that cannot be merged (another plan, physics or package)."""


# ---------------------------------------------------------------- learners
def stage1_levels(factors=tuple(choice_study.FACTORS)) -> list[tuple[int, ...]]:
    """The thesis's learner, then each factor of ``factors`` alone at each of
    its candidate levels, in the table's order (A ... E; cap before bonus)."""
    n = len(choice_study.FACTORS)
    out = [(0,) * n]
    for j, f in enumerate(choice_study.FACTORS):
        if f in factors:
            for i in range(1, len(choice_study.FACTORS[f])):
                out.append(tuple(i if k == j else 0 for k in range(n)))
    return out


def _levels_of(name: str, levels_list) -> tuple[int, ...]:
    got = {choice_study.combo_name(lv): lv for lv in levels_list}
    return got[name]


def screen(table: dict, levels_list) -> dict:
    """The amendment's pass rule on the stage-1 table, and stage 2's learners.

    A factor passes if it is eligible and ranks strictly before the thesis's
    learner by the pooled KM median, then the pooled mean ("never" = U + 1);
    the tie-break of fewer factors never favours a factor, so equal median and
    equal mean do not pass. Stage 2: the thesis's learner, each passing factor
    alone, and the combination of all passing factors, C at the passing level
    that ranked first (median, mean, the table's order); the combination runs
    once where it is one of them.

    Returns:
      {"passing": [names], "rows": {name: {"passes", "why"}}, "combination":
      name or None, "stage2": [names], "stage2_levels": [levels]}.
    """
    rows = table["rows"]
    order = list(rows)

    def rank(n):
        m = rows[n]["pooled_km_median"]
        return (math.inf if m is None else m, rows[n]["pooled_censored_mean"])

    base = rank(choice_study.THESIS_COMBO)
    verdict, passing = {}, []
    for n in order:
        if n == choice_study.THESIS_COMBO:
            continue
        if not rows[n]["eligible"]:
            ok, why = False, "not eligible: final SP lower on some task"
        elif rank(n) < base:
            ok, why = (
                True,
                f"ranks before the thesis's learner ({_r(rank(n))} vs {_r(base)})",
            )
        else:
            ok, why = (
                False,
                "does not rank before the thesis's learner "
                f"({_r(rank(n))} vs {_r(base)})",
            )
        verdict[n] = {"passes": ok, "why": why}
        if ok:
            passing.append(n)
    lv = {n: _levels_of(n, levels_list) for n in passing}
    combo = None
    if passing:
        per_factor: dict = {}
        for n in sorted(passing, key=lambda n: (rank(n), order.index(n))):
            j = next(k for k, i in enumerate(lv[n]) if i)
            per_factor.setdefault(j, lv[n][j])  # the first-ranked level
        combo = tuple(per_factor.get(k, 0) for k in range(len(choice_study.FACTORS)))
    stage2 = [] if not passing else [(0,) * len(choice_study.FACTORS)]
    stage2 += [lv[n] for n in passing]
    if combo is not None and combo not in stage2:
        stage2.append(combo)
    return {
        "passing": passing,
        "rows": verdict,
        "combination": None if combo is None else choice_study.combo_name(combo),
        "stage2": [choice_study.combo_name(x) for x in stage2],
        "stage2_levels": [list(x) for x in stage2],
    }


def _r(k) -> str:
    m = "never" if math.isinf(k[0]) else f"{k[0]:g}"
    return f"median {m}, mean {k[1]:.3f}"


def stage_learners(levels_list, tasks) -> dict:
    """{learner name: {task: LearnerConfig overrides}} of combinations."""
    return {
        choice_study.combo_name(lv): {
            t: choice_study.combo_overrides(lv, t) for t in tasks
        }
        for lv in levels_list
    }


def confirm_learners(tasks) -> dict:
    """The preset ``"chosen"``, the thesis's learner and random order, as
    overrides per task.

    Raises:
      ExperimentError: no preset "chosen" yet.
    """
    from aicsm_jax import learners

    if "chosen" not in learners.PRESETS:
        raise ExperimentError(
            'no preset "chosen" (LearnerConfig.preset) yet: the '
            "confirmation runs after stage 2's decision and its preset"
        )
    d = learners.LearnerConfig()
    out = {}
    for t in tasks:
        cfg = learners.LearnerConfig.preset("chosen", t)
        out.setdefault("chosen", {})[t] = {
            f.name: getattr(cfg, f.name)
            for f in dataclasses.fields(cfg)
            if getattr(cfg, f.name) != getattr(d, f.name)
        }
        out.setdefault("thesis", {})[t] = {}
        out.setdefault("random", {})[t] = {"learner": "random"}
    return out


# ------------------------------------------------------------------- plan
def h200_seconds(task_name: str, runs: int, updates: int) -> float:
    """A program's time on one H200 by ``H200_RUNS_S`` (compilation included)."""
    x = [r for r, _ in H200_RUNS_S]
    y = [s for _, s in H200_RUNS_S]
    if runs <= x[-1]:
        t40 = float(np.interp(runs, x, y))
    else:
        t40 = y[-1] + (runs - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2])
    t40 *= H200_TASK_FACTOR.get(task_name, H200_OTHER_FACTOR)
    c = H200_COMPILE_S
    return c + (t40 - c) * updates / 40.0


def options_of(settings: dict, task_name: str, block: int) -> ablation.Options:
    """The ablation options of a program: the stage's settings, the task's
    seeds and budget, the block's base seed and the fixed physics."""
    per = settings["per_task"][task_name]
    return ablation.Options(
        seeds=int(per["seeds"]),
        updates=int(per["updates"]),
        init_updates=settings["init_updates"],
        delta=int(settings["delta"]),
        rollouts=int(settings["rollouts"]),
        gp_steps=int(settings["gp_steps"]),
        gp_restarts=int(settings["gp_restarts"]),
        chunk=settings["chunk"],
        seed=int(block),
        backend=PHYSICS["backend"],
        batch_mode=PHYSICS["batch_mode"],
        physics=PHYSICS["physics"],
        toy_params=settings["toy_params"],
    )


def make_plan(stage, learners: dict, settings: dict, blocks) -> dict:
    """The programs of a stage (``stage``: 1, 2 or ``"confirm"``) and their
    split into steps, with every program's spec fingerprint.

    Args:
      learners: {name: {task: overrides}} (``stage_learners``, ...).
      settings: {"tasks", "per_task": {task: {"seeds", "updates"}},
        "init_updates", "delta", "rollouts", "gp_steps", "gp_restarts",
        "chunk", "toy_params"}.
      blocks: the seed blocks' base seeds.
    """
    programs = []
    for t in settings["tasks"]:
        groups = choice_study.joint_groups([(n, kw[t]) for n, kw in learners.items()])
        per = settings["per_task"][t]
        for b in blocks:
            for g, members in groups.items():
                spec = choice_study.group_spec(
                    t, options_of(settings, t, b), b, members
                )
                runs = len(members) * int(per["seeds"])
                programs.append(
                    {
                        "task": t,
                        "block": int(b),
                        "group": g,
                        "learners": [ns for ns in members.values()],
                        "overrides": [dict(kw) for kw in members],
                        "runs": runs,
                        "fingerprint": fingerprint(spec),
                        "estimate_s": round(
                            h200_seconds(t, runs, int(per["updates"])), 1
                        ),
                    }
                )
    steps, cur, tot = [], [], 0.0
    for i, p in enumerate(programs):
        if cur and tot + p["estimate_s"] > STEP_BUDGET_S:
            steps.append(cur)
            cur, tot = [], 0.0
        cur.append(i)
        tot += p["estimate_s"]
    if cur:
        steps.append(cur)
    return {
        "stage": stage,
        "physics": dict(PHYSICS),
        "settings": settings,
        "blocks": [int(b) for b in blocks],
        "learners": learners,
        "programs": programs,
        "steps": steps,
    }


def plan_id(plan: dict) -> str:
    """A short digest of a plan (what every summary of it must share): its
    learners, settings, physics, programs with their fingerprints and steps,
    not the time estimates."""
    plan = dict(plan)
    plan["programs"] = [
        {k: v for k, v in p.items() if k != "estimate_s"} for p in plan["programs"]
    ]
    text = json.dumps(plan, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def step_estimates(plan: dict) -> list[float]:
    """Each step's estimated time (s) on one H200."""
    return [sum(plan["programs"][i]["estimate_s"] for i in s) for s in plan["steps"]]


def dry_run_lines(plan: dict) -> list[str]:
    """What ``--dry-run`` prints: the steps, their programs and estimates."""
    est = step_estimates(plan)
    runs = sum(p["runs"] for p in plan["programs"])
    head = (
        f"stage {plan['stage']}: {len(plan['learners'])} learners "
        f"({', '.join(plan['learners'])}), {runs:,d} runs in "
        f"{len(plan['programs'])} programs, {len(plan['steps'])} steps, "
        f"~{sum(est):,.0f} s in all; estimates by the {RATE_NOTE}; "
        f"step budget {STEP_BUDGET_S:.0f} s, limit {STEP_LIMIT_S:.0f} s"
    )
    out = [head]
    for k, (s, e) in enumerate(zip(plan["steps"], est, strict=True), 1):
        progs = "; ".join(
            f"{p['task']} seed{p['block']} {p['group']} ({p['runs']} runs, "
            f"~{p['estimate_s']:.0f} s)"
            for p in (plan["programs"][i] for i in s)
        )
        out.append(f"  step {k}: ~{e:.0f} s: {progs}")
    return out


# --------------------------------------------------------------- summaries
_PHYSICS_VERSIONS = ("aicsm_jax", "jax", "mujoco", "mujoco_mjx", "numpy")


_COUNTS = ("updates_to_success", "rollouts_to_success")  # inf: never


def encode(o: dict) -> dict:
    """Per-seed outcomes (``choice_study.outcomes``) as JSON lists ("never": null)."""
    out = {
        k: [
            None if (f := finite_or_none(v)) is None else int(f)
            for v in np.asarray(o[k], float)
        ]
        for k in _COUNTS
        if k in o
    }
    out["final_sp"] = [float(v) for v in np.asarray(o["final_sp"])]
    return out


def decode(o: dict) -> dict:
    """``encode``'s lists as arrays again."""
    out = {
        k: np.asarray([math.inf if v is None else float(v) for v in o[k]], float)
        for k in _COUNTS
        if k in o
    }
    out["final_sp"] = np.asarray(o["final_sp"], float)
    return out


def merge(summaries: list[dict], plan: dict | None = None) -> dict:
    """Every step of one plan, checked, into {task: {name: outcomes}} with the
    blocks' seeds stacked in order.

    Raises:
      SummaryError: summaries of other plans (settings, learners, physics,
        specs) or package versions, a step twice or missing.
    """
    if not summaries:
        raise SummaryError("no summaries to merge")
    plan = plan or summaries[0]["plan"]
    pid = plan_id(plan)
    vers = None
    by_step: dict = {}
    for s in summaries:
        if s.get("format") != FORMAT:
            raise SummaryError(f"not a choice-stage summary: {s.get('format')!r}")
        if s["plan_id"] != pid or plan_id(s["plan"]) != pid:
            what = [
                k
                for k in ("stage", "physics", "settings", "learners", "programs")
                if s["plan"].get(k) != plan.get(k)
            ]
            raise SummaryError(
                f"step {s['step']}'s summary is of another plan (differs in "
                f"{', '.join(what) or 'its digest'}); summaries of one stage must "
                "share physics, settings, learners and specs"
            )
        v = {k: s["versions"].get(k) for k in _PHYSICS_VERSIONS}
        if vers is not None and v != vers:
            raise SummaryError(
                f"step {s['step']} ran with other package versions ({v} vs {vers})"
            )
        vers = v
        if s["step"] in by_step:
            raise SummaryError(f"step {s['step']} is given twice")
        by_step[s["step"]] = s
    missing = [k for k in range(1, len(plan["steps"]) + 1) if k not in by_step]
    if missing:
        raise SummaryError(f"steps {missing} of {len(plan['steps'])} have no summary")
    got: dict = {}
    for k in sorted(by_step):
        for prog in by_step[k]["programs"]:
            for name, o in prog["outcomes"].items():
                got.setdefault(prog["task"], {}).setdefault(name, {})[prog["block"]] = (
                    decode(o)
                )
    out: dict = {}
    for t, names in got.items():
        for name in plan["learners"]:
            blocks = names[name]
            keys = set.intersection(*(set(blocks[b]) for b in plan["blocks"]))
            out.setdefault(t, {})[name] = {
                key: np.concatenate([blocks[b][key] for b in plan["blocks"]])
                for key in sorted(keys)
            }
    return out


# ------------------------------------------------------------ confirmation
def confirm_table(data: dict, updates: dict) -> dict:
    """The confirmation's statistics per task and learner, 5.4's censored ones:
    the KM median of updates to success with its 95 % interval, the share at
    full success by the last update, final SP, the median rollouts to success,
    and for the preset the log-rank test and the permutation test of final SP
    against the thesis's learner and against random order.

    Args:
      data: {task: {"chosen" | "thesis" | "random": outcomes}} (``merge``).
      updates: {task: the update budget (censoring point)}.
    """
    from aicsm_jax.experiments import stats

    out: dict = {}
    for t, rows in data.items():
        U = int(updates[t])
        out[t] = {}
        for name, o in rows.items():
            first, sp = o["updates_to_success"], o["final_sp"]
            roll = o.get("rollouts_to_success", np.full(first.shape, np.inf))
            row = {
                "km": stats.km_median(first, U),
                "success_by_last_pct": 100.0 * float(np.isfinite(first).mean()),
                "final_sp_mean": float(sp.mean()),
                "median_rollouts_to_success": (
                    float(np.median(roll[np.isfinite(roll)]))
                    if np.isfinite(roll).any()
                    else None
                ),
            }
            if name == "chosen":
                for other in ("thesis", "random"):
                    b = rows[other]
                    row[f"logrank_vs_{other}"] = stats.logrank(
                        first, b["updates_to_success"], U
                    )
                    row[f"permutation_final_sp_vs_{other}"] = stats.permutation_test(
                        sp, b["final_sp"]
                    )
            out[t][name] = row
    return out


def confirm_markdown(table: dict) -> str:
    """``confirm_table`` as Markdown, one row per task and learner."""

    def f(v):
        return "never" if v is None else f"{v:g}"

    head = ["task", "learner", "KM median [95 %]", "% by last update", "final SP"]
    head += ["median rollouts to success", "log-rank p vs thesis / random"]
    head += ["final SP permutation p vs thesis / random"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t, rows in table.items():
        for name, r in rows.items():
            km = r["km"]
            cells = [t, name, f"{f(km['median'])} [{f(km['ci'][0])}, {f(km['ci'][1])}]"]
            cells += [f"{r['success_by_last_pct']:.0f}", f"{r['final_sp_mean']:.3f}"]
            cells.append(f(r["median_rollouts_to_success"]))
            if name == "chosen":
                cells.append(
                    f"{r['logrank_vs_thesis']['p']:.2g} / "
                    f"{r['logrank_vs_random']['p']:.2g}"
                )
                p_t = r["permutation_final_sp_vs_thesis"]["p"]
                p_r = r["permutation_final_sp_vs_random"]["p"]
                cells.append(f"{p_t:.2g} / {p_r:.2g}")
            else:
                cells += ["", ""]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
