"""Runs the learner choice in stages and steps, and applies its rule to the summaries.

The stages are those of docs/design.md ("Beyond the thesis: candidates and the
choice rule", amendment of 2026-12-22): stage 1 screens the thesis's learner
and each factor alone on seed blocks 0 and 1000, stage 2 runs the thesis's
learner, the passing factors and their combination on blocks 2000 and 3000,
and the confirmation runs the preset "chosen" on block 6000. Every run is on
MJX-JAX with the scenes' solver settings, worlds by vmap. A stage is split
into steps that end within 9 minutes on one GPU by the measured H200 rate;
``--step K`` runs (or resumes) one, keeps its studies under --out and writes
one summary ``<stage>_step<K>.json`` into --summaries (updates to success and
final SP per seed and learner, the plan with its spec fingerprints, device,
versions, commit). ``--decide`` merges a stage's summaries and applies the
rule on the CPU from them alone (``<stage>.json`` and ``<stage>.md``).

  python scripts/choose_learner.py --stage 1 --dry-run
  python scripts/choose_learner.py --stage 1 --step 1 \\
      --summaries results/choose-learner_ball_in_cup+basketball_seed0
  python scripts/choose_learner.py --stage 1 --decide \\
      --summaries results/choose-learner_ball_in_cup+basketball_seed0
  python scripts/choose_learner.py --stage 2 --dry-run   # reads stage 1's summaries
  python scripts/choose_learner.py --confirm --dry-run
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from aicsm_jax.experiments import choice_stages as cs
from aicsm_jax.experiments import choice_study
from aicsm_jax.io import write_json, write_text
from aicsm_jax.study import ResultsError

ROOT = Path(__file__).resolve().parents[1]


def parse(argv=None):
    from aicsm_jax import _flags

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--stage", type=int, choices=[1, 2])
    what.add_argument("--confirm", action="store_true", help="the confirmation")
    todo = p.add_mutually_exclusive_group(required=True)
    todo.add_argument("--dry-run", action="store_true", help="print the steps")
    todo.add_argument("--step", type=int, help="run (or resume) step K (1-based)")
    todo.add_argument("--decide", action="store_true", help="the rule on the summaries")
    p.add_argument(
        "--summaries",
        default="results/choose-learner_ball_in_cup+basketball_seed0",
        help="folder of the summaries (written and read)",
    )
    p.add_argument(
        "--stage1",
        default=None,
        help="folder of stage 1's summaries (default: --summaries)",
    )
    p.add_argument("--out", default="runs/choose-learner", help="the studies")
    p.add_argument("--commit", default=None, help="git commit to record")
    p.add_argument("--cache-dir", default=None, help="XLA compilation cache")
    # the design's settings; other values only for a toy-size check
    p.add_argument("--task", nargs="+", default=list(cs.TASKS))
    _flags.add_dataclass_flags(  # seeds per block, the chunk: StudySpec's
        p,
        "StudySpec",
        _flags.table()["study_spec"],
        _flags.STUDY_LEGACY_FLAGS,
        only=("n_seeds", "chunk"),
        given={
            "n_seeds": (100, 100),
            "chunk": (None, "a divisor of the updates in 5..10"),
        },
    )
    # the learner's and the task's quantities: their flags, help and aliases
    # from the one generator (aicsm_jax._flags), the design's defaults
    _flags.add_dataclass_flags(
        p,
        "LearnerConfig",
        _flags.table()["learner_config"],
        _flags.LEARNER_LEGACY_FLAGS,
        only=("n_updates", "n_init_updates", "n_rollouts", "gp_steps", "gp_restarts"),
        given={"n_init_updates": (None, "the task's, 6 / 5")},
    )
    _flags.add_dataclass_flags(
        p, "TaskOptions", _flags.table()["task_options"], only=("toy_params",)
    )
    p.add_argument(
        "--factors",
        nargs="+",
        default=list(choice_study.FACTORS),
        choices=list(choice_study.FACTORS),
        help="stage 1's factors",
    )
    return p.parse_args(argv)


def settings_of(a, confirm: bool) -> dict:
    per = {t: {"seeds": a.n_seeds, "updates": a.n_updates} for t in a.task}
    tasks = list(a.task)
    if confirm and "toy" not in tasks:  # a toy-size check runs the toy task alone
        for t, kw in cs.CONFIRM_EXTRA.items():
            if t not in per:
                tasks.append(t)
                per[t] = dict(kw)
    return {
        "tasks": tasks,
        "per_task": per,
        "init_updates": a.n_init_updates,
        "delta": 2,
        "rollouts": a.n_rollouts,
        "gp_steps": a.gp_steps,
        "gp_restarts": a.gp_restarts,
        "chunk": a.chunk,
        "toy_params": a.toy_params,
        "factors": list(a.factors),
    }


def load_summaries(folder: Path, name: str) -> list[dict]:
    files = sorted(folder.glob(f"{name}_step*.json"))
    if not files:
        raise cs.SummaryError(f"no {name} summaries in {folder}")
    return [json.loads(f.read_text()) for f in files]


def merged(a, plan: dict, folder: Path, name: str) -> tuple[dict, dict]:
    """A stage's summaries merged under their own plan, which must have the
    physics, settings, learners and blocks that these flags give ``plan``
    (the specs' fingerprints are the summaries')."""
    summaries = load_summaries(folder, name)
    ran = summaries[0]["plan"]
    for k in ("stage", "physics", "settings", "learners", "blocks"):
        if ran.get(k) != plan.get(k):
            raise cs.SummaryError(
                f"the {name} summaries in {folder} ran with other {k} than "
                "these flags give"
            )
    return ran, cs.merge(summaries, ran)


def stage1_outcome(a) -> tuple[dict, dict, dict]:
    """Stage 1's plan (as run), table and screening, from its summaries."""
    plan, data = merged(a, plan_of(a, 1), Path(a.stage1 or a.summaries), "stage1")
    table = choice_study.outcome_table(data, a.n_updates)
    return plan, table, cs.screen(table, cs.stage1_levels(a.factors))


def plan_of(a, stage) -> dict:
    if stage == 1:
        learners = cs.stage_learners(cs.stage1_levels(a.factors), a.task)
        return cs.make_plan(1, learners, settings_of(a, False), cs.STAGE_BLOCKS[1])
    if stage == 2:
        _, _, scr = stage1_outcome(a)
        if not scr["passing"]:
            return {}
        levels = [tuple(x) for x in scr["stage2_levels"]]
        learners = cs.stage_learners(levels, a.task)
        s = settings_of(a, False)
        s["stage1_passing"] = scr["passing"]
        return cs.make_plan(2, learners, s, cs.STAGE_BLOCKS[2])
    s = settings_of(a, True)
    learners = cs.confirm_learners(s["tasks"])
    return cs.make_plan("confirm", learners, s, (cs.CONFIRM_BLOCK,))


def commit_of(given: str | None) -> str | None:
    if given:
        return given
    try:
        r = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            check=False,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def run_step(a, plan: dict, name: str) -> Path:
    from aicsm_jax._cache import compile_cache
    from aicsm_jax.machine import device_info, versions

    n = len(plan["steps"])
    if not 1 <= a.step <= n:
        raise SystemExit(f"error: --step must be in 1..{n}, got {a.step}")
    real = [t for t in plan["settings"]["tasks"] if t != "toy"]
    import jax

    if real and jax.default_backend() == "cpu":
        raise SystemExit(
            f"error: the stages run {real} on MJX-JAX on a GPU; JAX sees none here"
        )
    compile_cache(a.cache_dir)
    t0 = time.perf_counter()
    progs = []
    for i in plan["steps"][a.step - 1]:
        p = plan["programs"][i]
        o = cs.options_of(plan["settings"], p["task"], p["block"])
        members = {
            tuple(sorted(kw.items())): names
            for kw, names in zip(p["overrides"], p["learners"], strict=True)
        }
        spec = choice_study.group_spec(p["task"], o, p["block"], members)
        if cs.fingerprint(spec) != p["fingerprint"]:  # the plan is this code's
            raise SystemExit(f"error: program {i}'s spec differs from its plan")
        t1 = time.perf_counter()
        res, fps = choice_study.group_runs(
            p["task"], o, p["block"], members, Path(a.out), p["group"], progress=print
        )
        progs.append(
            {
                "task": p["task"],
                "block": p["block"],
                "group": p["group"],
                "fingerprint": p["fingerprint"],
                "study_fingerprints": fps,
                "wall_s": round(time.perf_counter() - t1, 1),
                "outcomes": {
                    nm: cs.encode(choice_study.outcomes(r)) for nm, r in res.items()
                },
            }
        )
    summary = {
        "format": cs.FORMAT,
        "format_version": cs.FORMAT_VERSION,
        "stage": plan["stage"],
        "step": a.step,
        "n_steps": n,
        "plan_id": cs.plan_id(plan),
        "physics": plan["physics"],
        "device": device_info(),
        "versions": versions(),
        "commit": commit_of(a.commit),
        "command": " ".join(["python", "scripts/choose_learner.py", *sys.argv[1:]]),
        "wall_s": round(time.perf_counter() - t0, 1),
        "programs": progs,
        "plan": plan,
    }
    path = Path(a.summaries) / f"{name}_step{a.step}.json"
    write_json(path, summary)
    print(f"wrote {path}")
    return path


def decide(a, plan: dict, name: str) -> None:
    folder = Path(a.summaries)
    if plan["stage"] == 1:
        plan, table, scr = stage1_outcome(a)
        decision = {"screening": scr}
        tail = f"Passing stage 1: {', '.join(scr['passing']) or 'none'}" + (
            f"; stage 2 runs {', '.join(scr['stage2'])}."
            if scr["passing"]
            else "; stage 2 is not run and no preset is chosen."
        )
        md = choice_study.choice_markdown(table, {"why": "see stage 2"}).split(
            "\nWinner by the rule"
        )[0]
        md += (
            "\n"
            + "\n".join(
                f"- {n}: {'passes' if v['passes'] else 'does not pass'}, {v['why']}"
                for n, v in scr["rows"].items()
            )
            + f"\n\n{tail}\n"
        )
    elif plan["stage"] == 2:
        plan, data = merged(a, plan, folder, name)
        table = choice_study.outcome_table(data, a.n_updates)
        decision = choice_study.choose(table)
        md = choice_study.choice_markdown(table, decision)
        tail = decision["why"]
    else:
        plan, data = merged(a, plan, folder, name)
        per = plan["settings"]["per_task"]
        table = cs.confirm_table(data, {t: v["updates"] for t, v in per.items()})
        decision, md, tail = {}, cs.confirm_markdown(table), "confirmation table"
    write_json(
        folder / f"{name}.json",
        {
            "stage": plan["stage"],
            "plan_id": cs.plan_id(plan),
            "table": table,
            "decision": decision,
            "physics": plan["physics"],
        },
    )
    write_text(folder / f"{name}.md", md)
    print(tail)


def main(argv=None) -> int:
    a = parse(argv)
    stage = "confirm" if a.confirm else a.stage
    name = "confirm" if a.confirm else f"stage{a.stage}"
    bad = [t for t in a.task if t not in (*cs.TASKS, "toy")]
    if bad:
        raise SystemExit(f"error: the choice runs on {list(cs.TASKS)}, got {bad}")
    try:
        plan = plan_of(a, stage)
        if not plan:
            print("stage 2 is not run: no factor passed stage 1; no preset is chosen")
            return 0
        if a.dry_run:
            print("\n".join(cs.dry_run_lines(plan)))
        elif a.decide:
            decide(a, plan, name)
        else:
            run_step(a, plan, name)
    except (cs.SummaryError, cs.ExperimentError, ResultsError) as e:
        raise SystemExit(f"error: {e}") from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
