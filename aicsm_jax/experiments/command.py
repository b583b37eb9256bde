"""The command line of the experiments: one subcommand per experiment, and ``all``.

``scripts/thesis_experiments.py NAME ...`` and ``aicsm-jax experiment NAME ...``
parse the same flags and reach the same runs. Each experiment's flags are the
fields of its options dataclass; a flag not given keeps the ``--scale`` preset.
The parser reads them from the flag table (``aicsm_jax._flags``), so parsing and
``--help`` import no experiment module (nor JAX); ``main`` imports them.
"""

from __future__ import annotations

import argparse
import sys

from aicsm_jax import _flags
from aicsm_jax._cache import compile_cache
from aicsm_jax.task_options import default_backend, task_arg

_TABLE = _flags.table()
# Where experiments write unless --out names a folder: one of the user's, beside
# `aicsm-jax run`'s runs/ (ignored by git), never the committed results/.
DEFAULT_OUT = "runs/experiments"
EXP_HELP = "an experiment of the thesis's chapter 5, or all of them in sequence"

# TaskOptions flags not given parse to None: the --scale preset's value stays
# (runner.resolve_options); the help shows the presets' own.
_NOT_GIVEN = {
    "seed": (None, 0),
    "horizon": (None, "the task's own"),
    "batch_mode": (None, "auto"),
    "backend": (None, "mjx"),
    "physics": (None, "the scene's"),
    "impl": (None, "jax"),
    "toy_params": (None, "the preset's"),
    "preset": (None, "none, the defaults"),
}


def _add_common(p: argparse.ArgumentParser, name: str | None) -> None:
    """Every experiment's flags: which tasks, how large, where, the task options
    (``TaskOptions``, through the one generator), what to do, then the
    experiment's own (``all``: ``--every-task`` instead)."""
    p.add_argument(
        "--task",
        nargs="+",
        type=task_arg,
        default=["ball_in_cup"],
        metavar="TASK",
        help=f"one or more tasks of {_TABLE['task_names']} or user tasks "
        "'package.module:factory' (each gets OUT/<experiment>/<task name>/)",
    )
    p.add_argument(
        "--scale",
        choices=_TABLE["scales"],
        default="full",
        help="size preset: small = tiny sizes (seconds on a CPU); full = the sizes "
        "of docs/results.md (sized for a GPU; --dry-run says how long); budget = "
        "full cut to about 8 minutes of GPU rollouts",
    )
    p.add_argument(
        "--out",
        default=DEFAULT_OUT,
        help=f"output folder, a folder of yours (default: {DEFAULT_OUT}; the "
        "repository's committed results/ is written only when named)",
    )
    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _TABLE["task_options"],
        given=_NOT_GIVEN,
        types={"preset": (_flags.preset_arg, _flags.preset_metavar())},
    )
    _add_actions(p)
    _add_time_model(p)
    if name is None:
        first_only = [
            n for n, e in _TABLE["experiments"].items() if e["first_task_only"]
        ]
        p.add_argument(
            "--every-task",
            action="store_true",
            help="also run the experiments that all runs on the first --task only "
            f"(those the thesis ran on ball-in-a-cup alone: {', '.join(first_only)}) "
            "on every task",
        )
        _add_shared(p)
        return
    _add_own(p, name)


def _add_actions(p: argparse.ArgumentParser) -> None:
    """What to do with the runs: recompute, go on past divergence, re-analyse,
    only plan; the compilation cache."""
    p.add_argument("--force", action="store_true", help="recompute finished results")
    _flags.add_allow_divergence(p)
    p.add_argument(
        "--reanalyse",
        action="store_true",
        help="recompute the numbers, figures and claims of finished results from "
        "their saved studies, without running them again",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan (commands, rollouts, time) without running",
    )
    p.add_argument(
        "--cache-dir",
        default=None,
        help="JAX persistent compilation cache folder (default: as aicsm-jax run)",
    )
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="do not keep compiled programs on disk",
    )


def _add_time_model(p: argparse.ArgumentParser) -> None:
    """``--dry-run``'s time model: the fields of ``time_model.TimeModel``."""
    _flags.add_dataclass_flags(p, "TimeModel", _TABLE["time_model"])


def _add_own(p: argparse.ArgumentParser, name: str) -> None:
    """The fields of experiment ``name``'s options beyond ``TaskOptions``; not
    given, each keeps the ``--scale`` preset's value. ``--seeds`` is also
    ``--n-seeds`` (``aicsm-jax run``'s and ``StudySpec.n_seeds``' quantity)."""
    rows = _TABLE["experiments"][name]["options"]
    fields = [r["name"] for r in rows]
    _flags.add_dataclass_flags(
        p,
        f"{name}'s own options",
        rows,
        only=fields,
        given=dict.fromkeys(fields, (None, "the --scale preset's")),
        aliases={"seeds": ["--n-seeds"]},
    )


def _add_shared(p: argparse.ArgumentParser) -> None:
    """``all``: the own options every experiment has (the seed count, PoWER's
    rollouts and importance sampler), given to each; not given, each keeps its
    ``--scale`` preset's value."""
    exps = list(_TABLE["experiments"].values())
    names = [
        r["name"]
        for r in exps[0]["options"]
        if all(r["name"] in [s["name"] for s in e["options"]] for e in exps)
    ]
    _flags.add_dataclass_flags(
        p,
        "every experiment's options",
        exps[0]["options"],
        only=names,
        given=dict.fromkeys(names, (None, "each experiment's --scale preset")),
        aliases={"seeds": ["--n-seeds"]},
    )


def populate(sub) -> None:
    """Adds one subparser per experiment, and ``all``, to ``sub``."""
    for name, exp in _TABLE["experiments"].items():
        s = sub.add_parser(name, help=f"thesis section {exp['section']}")
        _add_common(s, name)
    a = sub.add_parser("all", help="every experiment in sequence (sizes from --scale)")
    _add_common(a, None)


def build_parser(prog: str = "thesis_experiments.py") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description="Regenerate the experiments of the thesis's chapter 5."
    )
    populate(
        p.add_subparsers(dest="exp", required=True, metavar="EXPERIMENT", help=EXP_HELP)
    )
    return p


def add_parser(subparsers, help: str) -> None:
    """``aicsm-jax experiment NAME ...``: the same subcommands as the script."""
    p = subparsers.add_parser("experiment", help=help)
    populate(
        p.add_subparsers(dest="exp", required=True, metavar="EXPERIMENT", help=EXP_HELP)
    )
    p.set_defaults(fn=main, prog=("aicsm-jax", "experiment"))


def check_out(args: argparse.Namespace) -> None:
    """Exits with one line for an ``--out`` that names no folder (the numbers
    are checked by the dataclasses they go into, ``resolve``)."""
    if not str(args.out).strip():
        raise SystemExit(f"error: --out must name a folder, got {args.out!r}")


def resolve(args: argparse.Namespace):
    """The flags as dataclasses, once: every experiment's options (the
    ``--scale`` preset with the flags given on top) and the driver's.

    A number that a dataclass refuses (``TaskOptions``, the experiments'
    ``ExperimentOptions``, ``TimeModel``: the one check of each) exits with
    its message in one line, naming the flag.
    """
    from aicsm_jax.experiments import runner

    try:
        return runner.resolve_all(args), runner.driver_options(args)
    except ValueError as e:
        # a field refused is a flag of the same name (args' names)
        raise SystemExit(f"error: {_flags.flag_error(str(e), vars(args))}") from None


def mjx_on_cpu_note(args: argparse.Namespace) -> str | None:
    """One line for stderr where a built-in task's physics will be MJX on a
    machine without an accelerator because ``--backend`` was not given.

    The experiments keep MJX as their default everywhere (the committed runs'
    specs name it, and a changed default would make them differ), so on a CPU
    the user is told how slow that is and how to pick MuJoCo C instead.
    """
    # default_backend is the machine rule `run` applies: "c" where a built-in
    # MuJoCo task has no GPU to run MJX on.
    if args.backend is not None or all(default_backend(t)[0] != "c" for t in args.task):
        return None
    return (
        "note: no GPU found, and these experiments' physics is MJX unless "
        "--backend c is given (MJX on a CPU: hours at --scale full; MuJoCo C: "
        "minutes); pass --backend c, or --backend mjx to silence this"
    )


def skipped_note(args: argparse.Namespace) -> str | None:
    """One line where ``all`` leaves tasks out of some experiments: which
    experiments, which tasks, why, and the flag that runs them everywhere."""
    tasks = list(dict.fromkeys(args.task))
    if args.exp != "all" or args.every_task or len(tasks) < 2:
        return None
    names = [n for n, e in _TABLE["experiments"].items() if e["first_task_only"]]
    return (
        f"note: all runs {', '.join(names)} on the first --task only "
        f"({tasks[0]}): skipped for {', '.join(tasks[1:])} (the thesis ran "
        "them on ball-in-a-cup alone); --every-task runs them on every task"
    )


def _without_gpu() -> bool:
    import jax

    return jax.default_backend() == "cpu"


def main(args: argparse.Namespace) -> int:
    """Runs (or with --dry-run plans) the experiments ``args`` name."""
    check_out(args)
    from aicsm_jax.experiments import EXPERIMENTS, REGISTRY, runner
    from aicsm_jax.io import os_error_text
    from aicsm_jax.study import DivergenceError, ResultsError, allowing_divergence
    from aicsm_jax.tasks import TaskError

    if not hasattr(args, "argv"):
        args.argv = sys.argv[2:]  # the console script: aicsm-jax experiment ...
    options, d = resolve(args)
    if not args.no_compile_cache:
        compile_cache(args.cache_dir)
    if args.exp == "all":
        plan = []
        for name in EXPERIMENTS:
            first_only = REGISTRY[name].first_task_only and not args.every_task
            plan += [(name, t) for t in (args.task[:1] if first_only else args.task)]
    else:
        plan = [(args.exp, t) for t in args.task]
    drv = runner.Driver(options, d)
    for name, t in plan:  # before anything runs: a refusal costs nothing
        try:
            drv.check(name, t)
        except (TaskError, ValueError) as e:
            raise SystemExit(f"error: {e}") from None
    note = mjx_on_cpu_note(args)
    if note:
        print(note, file=sys.stderr)
    skipped = skipped_note(args)
    if skipped:  # the dry run's plan is on stdout, so is its note
        print(skipped, file=sys.stdout if args.dry_run else sys.stderr)
    if args.dry_run:
        _dry_run(args, drv, plan)
        return 0
    try:
        with allowing_divergence(getattr(args, "allow_divergence", False)):
            for t in dict.fromkeys(args.task):
                drv.run_shared_power(t)
            for name, t in plan:
                drv.run_experiment(name, t)
    except (TaskError, ResultsError, DivergenceError, ValueError, MemoryError) as e:
        # a user task that cannot be loaded, a study refused (busy, another
        # study's files), settings that cannot run
        raise SystemExit(f"error: {e}") from None
    except OSError as e:
        raise SystemExit(
            f"error: cannot write into --out {args.out}: {os_error_text(e)}"
        ) from None
    return 0


def _dry_run(args: argparse.Namespace, drv, plan: list) -> None:
    """--dry-run: each experiment's plan (the driver prints it), then the
    totals and what the time model and --out mean for them."""
    from aicsm_jax.tasks import TaskError

    keys = ("rollouts", "physics_steps", "sequential_rollouts", "programs")
    total = dict.fromkeys((*keys, "rollout_time_s"), 0)
    reused = 0
    for name, t in plan:
        try:
            est = drv.plan_experiment(name, t)
        except (TaskError, ValueError) as e:
            raise SystemExit(f"error: {e}") from None
        for k in total:
            total[k] += est[k]
        reused += est["reuses_out"]
    print(
        f"total: {total['rollouts']:,d} rollouts, {total['physics_steps']:,d} "
        f"physics steps, {total['sequential_rollouts']} sequential batches, "
        f"~{total['rollout_time_s']:.0f} s of rollouts by the time model "
        f"(MJX: --step-ms {args.step_ms}, --world-us {args.world_us}; "
        f"MuJoCo C: --c-step-us {args.c_step_us}), "
        f"{total['programs']} programs to compile (not included)"
    )
    if args.backend != "c" and _without_gpu():
        print(
            "note: the MJX figures of this time model are those of one H100 "
            "GPU (--step-ms, --world-us); this machine has none, and MJX on a "
            "CPU takes far longer; --backend c plans with the CPU's MuJoCo C "
            "model (--c-step-us)"
        )
    if reused:
        print(
            f"{reused} of {len(plan)} would reuse what --out {args.out} holds "
            "(marked REUSED above; the totals count them as if run); pass "
            "--force or a fresh --out to compute everything"
        )
