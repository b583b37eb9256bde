"""Runs the choice study of a learner beyond the thesis's and applies its rule.

The candidates, the seed blocks and the rule are those of docs/design.md
("Beyond the thesis: candidates and the choice rule"); the machinery is the
ablation's (``aicsm_jax.experiments.ablation``: ``FACTORS``, ``choice_runs``,
``choice_table``, ``choose``). Combinations that differ only in how the next
task is chosen run as one joint program per seed block. Writes, under --out:
every study (``<task>/seed<block>/<group>/``), ``choice_raw.npz`` (updates to
success and final SP per seed), ``choice.json`` (options, table, decision)
and ``choice.md`` (the table), and prints the winner.

  python scripts/choose_learner.py --dry-run
  python scripts/choose_learner.py --task ball_in_cup basketball --out runs/choose
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from aicsm_jax.analysis import updates_to_success
from aicsm_jax.experiments import ablation
from aicsm_jax.experiments.common import get_task, steps_per_rollout, write_json
from aicsm_jax.experiments.runner import batches_time
from aicsm_jax.io import write_npz, write_text
from aicsm_jax.learners import LearnerConfig


def parse(argv=None) -> argparse.Namespace:
    d = LearnerConfig()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", nargs="+", default=["ball_in_cup", "basketball"])
    p.add_argument(
        "--blocks", type=int, nargs="+", default=list(ablation.CHOICE_BLOCKS)
    )
    p.add_argument("--seeds", type=int, default=100, help="seeds per block")
    p.add_argument("--updates", type=int, default=40)
    p.add_argument("--init-updates", type=int, default=None)
    p.add_argument("--delta", type=int, default=2)
    p.add_argument("--rollouts", type=int, default=10)
    p.add_argument("--gp-steps", type=int, default=d.gp_steps)
    p.add_argument("--gp-restarts", type=int, default=d.gp_restarts)
    p.add_argument(
        "--factors",
        nargs="+",
        default=list(ablation.FACTORS),
        choices=list(ablation.FACTORS),
        help="factors varied (the others stay at the thesis's level)",
    )
    p.add_argument("--backend", choices=["mjx", "c"], default="mjx")
    p.add_argument("--batch-mode", choices=["auto", "vmap", "map"], default="auto")
    p.add_argument("--toy-params", type=int, default=4)
    p.add_argument("--out", default="runs/choose-learner", help="output folder")
    p.add_argument("--dry-run", action="store_true", help="print runs and time")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse(argv)
    o = ablation.Options(
        seeds=a.seeds,
        updates=a.updates,
        init_updates=a.init_updates,
        delta=a.delta,
        rollouts=a.rollouts,
        gp_steps=a.gp_steps,
        gp_restarts=a.gp_restarts,
        backend=a.backend,
        batch_mode=a.batch_mode,
        toy_params=a.toy_params,
    )
    levels = ablation.combos(tuple(a.factors))
    tasks = [get_task(t, o) for t in a.task]
    plan = ablation.choice_plan(tasks, o, a.blocks, levels)
    t = sum(
        batches_time(plan["batches"][k.name], steps_per_rollout(k), a.backend)
        for k in tasks
    )
    print(
        f"{len(levels)} combinations, {len(a.task)} task(s), {len(a.blocks)} "
        f"block(s) of {a.seeds} seeds: {plan['runs']:,d} runs in "
        f"{plan['programs']} joint programs, ~{t:,.0f} s of rollouts by the "
        f"time model ({a.backend}; compilation not included)"
    )
    if a.dry_run:
        return 0
    out = Path(a.out)
    results = {k.name: ablation.choice_runs(k, o, a.blocks, levels, out) for k in tasks}
    raw = {}
    for tn, res in results.items():
        for name, r in res.items():
            raw[f"{tn}/{name}/updates_to_success"] = updates_to_success(
                r["success_rate"]
            )
            raw[f"{tn}/{name}/final_sp"] = np.asarray(r["sp_exp"])[:, -1]
    write_npz(out / "choice_raw.npz", raw)
    table = ablation.choice_table(results, a.updates)
    decision = ablation.choose(table)
    write_json(
        out / "choice.json",
        {
            "options": dataclasses.asdict(o),
            "tasks": a.task,
            "blocks": a.blocks,
            "factors": a.factors,
            "command": " ".join(["python", "scripts/choose_learner.py", *sys.argv[1:]]),
            "table": table,
            "decision": decision,
        },
    )
    write_text(out / "choice.md", ablation.choice_markdown(table, decision))
    print(f"winner: {decision['why']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
