"""The console script's parser: one small function per subcommand.

It imports neither JAX nor the modules that define the flags: the fields of
``LearnerConfig`` come from the flag table (``aicsm_jax._flags``), and each
subcommand's ``fn`` is a ``cmd_*`` function whose module imports its heavy
modules only when it runs.
"""

from __future__ import annotations

import argparse
import typing

from aicsm_jax import _flags
from aicsm_jax.console.cmd_results import cmd_export, cmd_plot
from aicsm_jax.console.cmd_run import cmd_run
from aicsm_jax.console.cmd_scene import cmd_export_scene, cmd_render, cmd_rollout
from aicsm_jax.console.environment import version
from aicsm_jax.console.options import NOT_GIVEN
from aicsm_jax.task_options import task_arg

TASKS = ["ball_in_cup", "basketball", "basketball2d", "toy"]  # tasks.TASK_NAMES
LOGGERS = ["csv", "tensorboard", "wandb"]  # loggers.NAMES
TASK_HELP = (
    f"a built-in task ({', '.join(TASKS)}) or a user task "
    "'package.module:factory' (importable from the current folder or PYTHONPATH; "
    "called with the task flags, aicsm_jax.tasks.protocol)"
)

TAU_HELP = (
    "task parameter, in the task's units: ball_in_cup's string length, 29-43 cm; "
    "basketball's basket distance, 120-240 cm (a user task: its own)"
)
HORIZON_HELP = "episode length, seconds (default: the task's own)"
STUDY_DIRS_HELP = "study folders, the --out of aicsm-jax run (one or more)"

# Why MJX-Warp is opt-in (docs/design.md, "MJX's two implementations").
WARP_NOTE = (
    "note: --impl warp is not the default: MJX-Warp passes the parity tests on "
    "a GPU but its learning check has not run yet (docs/design.md)"
)

# The subcommands in the order --help lists them, with their one-line help.
COMMANDS = {
    "run": "run a study (many seeds of one learner)",
    "plot": "plot one or more finished studies",
    "export": "tidy rows (seed x update x tau) of one or more studies",
    "rollout": "evaluate one policy on one task parameter",
    "render": "write a GIF and a PNG filmstrip of a rollout",
    "export-scene": "write a task's compiled scene at one task parameter (.mjb)",
    "experiment": "regenerate an experiment of the thesis's chapter 5",
}


def top_parser() -> tuple[argparse.ArgumentParser, typing.Any]:
    """The parser without any subcommand's flags: ``--version``, ``--help``."""
    p = argparse.ArgumentParser(
        prog="aicsm-jax",
        description="Active incremental learning of a contextual skill model "
        "(JAX + MJX).",
    )
    p.add_argument("--version", action="version", version=version())
    return p, p.add_subparsers(dest="cmd", required=True)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The console script's parser; with ``only`` a command, the experiments'
    subcommands are left out unless it is ``experiment``.

    It imports neither JAX nor the modules that define the flags: their fields
    come from the flag table (``aicsm_jax._flags``).
    """
    p, sub = top_parser()
    _add_run(sub)
    _add_plot(sub)
    _add_export(sub)
    _add_rollout(sub)
    _add_export_scene(sub)
    _add_render(sub)
    if only in (None, "experiment"):
        from aicsm_jax.experiments import command as experiments_command

        # aicsm-jax experiment NAME ...
        experiments_command.add_parser(sub, COMMANDS["experiment"])
    else:
        sub.add_parser("experiment", help=COMMANDS["experiment"])
    return p


# TaskOptions flags not given parse to None: the command decides (the machine's
# backend, the task's horizon, the scene's solver settings).
_TASK_NOT_GIVEN = {
    "horizon": (None, "the task's own"),
    "batch_mode": (None, "vmap with --backend c, else auto"),
    "backend": (None, "mjx where JAX sees a GPU, c on a machine without one"),
    "physics": (None, "the scene's"),
    "impl": (None, "jax"),
}


def _add_task_flags(p: argparse.ArgumentParser, only: tuple[str, ...]) -> None:
    """The ``TaskOptions`` flags ``only`` names, through the one generator (the
    experiments' parser makes the same flags from the same rows)."""
    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=only,
        given=_TASK_NOT_GIVEN,
    )


def _add_run(sub) -> None:
    r = sub.add_parser(
        "run",
        help=COMMANDS["run"],
        description="Runs a study; prints its JSON summary on stdout, progress on "
        "stderr.",
    )
    r.add_argument(
        "--task",
        type=task_arg,
        default="ball_in_cup",
        metavar="TASK",
        help=f"{TASK_HELP} (default: ball_in_cup)",
    )
    # StudySpec's fields that are no other dataclass's: the seed count (also
    # --seeds, as the experiments call it) and the chunk
    _flags.add_dataclass_flags(
        r,
        "StudySpec",
        _flags.table()["study_spec"],
        _flags.STUDY_LEGACY_FLAGS,
        only=("n_seeds", "chunk"),
    )
    _add_task_flags(r, ("seed", "horizon", "batch_mode", "backend", "physics", "impl"))
    _add_run_output(r)
    _add_run_learner(r)
    r.set_defaults(fn=cmd_run)


def _add_run_output(r: argparse.ArgumentParser) -> None:
    """``run``'s flags of where and how the study is written."""
    r.add_argument("--out", required=True, help="the study's folder")
    r.add_argument("--resume", action="store_true", help="continue the study in --out")
    r.add_argument(
        "--force",
        action="store_true",
        help="start from update 0 where --resume finds no checkpoint, or --out holds "
        "results without a config.json (they are overwritten); with --resume, "
        "adopt a config.json without its fingerprint (its files must match)",
    )
    r.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="do not keep compiled programs on disk (default: kept in "
        "$AICSM_JAX_CACHE_DIR or ~/.cache/aicsm_jax/xla)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    _flags.add_allow_divergence(r)
    r.add_argument(
        "--log",
        action="append",
        type=_flags.comma_list("--log", LOGGERS),
        default=[],
        metavar="|".join(LOGGERS),
        help="also log every update: csv (OUT/log.csv), tensorboard "
        "(OUT/tensorboard/, needs the tensorboard extra), wandb (needs the wandb "
        "extra; WANDB_MODE=offline keeps it on disk); repeatable or comma-separated",
    )


def _add_run_learner(r: argparse.ArgumentParser) -> None:
    """``run``'s LearnerConfig flags (every field) and ``--preset``."""
    names = _flags.add_dataclass_flags(
        r,
        "LearnerConfig",
        _flags.table()["learner_config"],
        _flags.LEARNER_LEGACY_FLAGS,
        several=("learner",),
    )
    r.add_argument(
        "--preset",
        type=_flags.preset_arg,
        metavar=_flags.preset_metavar(),
        default=None,
        help="a named learner (LearnerConfig.preset, docs/design.md); the "
        "LearnerConfig flags given override it (default: none, the defaults)",
    )
    # --learner keeps its default: a preset sets a learner's options, not which
    # learner runs (--learner active,random runs the preset's both ways)
    given = [n for n in names if n != "learner"]
    r.set_defaults(**dict.fromkeys(given, NOT_GIVEN))


def _add_plot(sub) -> None:
    pl = sub.add_parser("plot", help=COMMANDS["plot"])
    pl.add_argument("dirs", nargs="+", metavar="STUDY", help=STUDY_DIRS_HELP)
    pl.add_argument(
        "--out", default=None, help="folder for PNGs (default: the first STUDY)"
    )
    pl.add_argument(
        "--metric",
        choices=["sp_exp", "sp_lin"],
        default="sp_exp",
        help="skill performance curve (eq. 32, the mean reward over the task "
        "range, 0-1, no unit) with the exponential rewards of eq. (41), sp_exp, or "
        "the linear ones of eq. (44), sp_lin (default: sp_exp)",
    )
    pl.add_argument("--partial", action="store_true", help="plot unfinished studies")
    pl.set_defaults(fn=cmd_plot)


def _add_export(sub) -> None:
    ex = sub.add_parser(
        "export",
        help=COMMANDS["export"],
        description="One row per seed x policy update x task parameter: rewards of "
        "the CSM, task practised, skill performance (columns: aicsm_jax.export).",
    )
    ex.add_argument("dirs", nargs="+", metavar="STUDY", help=STUDY_DIRS_HELP)
    ex.add_argument(
        "--format",
        choices=["csv"],
        default="csv",
        help="csv: comma-separated with a header row, task parameters in the "
        "task's units (cm for the built-in tasks), rewards 0-1 (default: csv)",
    )
    ex.add_argument("--out", default=None, help="file to write (default: stdout)")
    ex.add_argument("--partial", action="store_true", help="export unfinished studies")
    ex.set_defaults(fn=cmd_export)


def _add_rollout(sub) -> None:
    ro = sub.add_parser("rollout", help=COMMANDS["rollout"])
    ro.add_argument("--task", type=task_arg, required=True, help=TASK_HELP)
    ro.add_argument("--tau", type=float, required=True, help=TAU_HELP)
    ro.add_argument(
        "--policy",
        default="demo",
        help="'demo' (the task's demonstration) or a .npy file of the policy's "
        "parameters (default: demo)",
    )
    _add_task_flags(ro, ("horizon", "backend", "physics", "impl"))
    ro.set_defaults(fn=cmd_rollout)


def _add_export_scene(sub) -> None:
    es = sub.add_parser(
        "export-scene",
        help=COMMANDS["export-scene"],
        description="Writes the MjModel a study simulates at --tau (its per-world "
        "fields set, its solver settings) as a binary model file, which MuJoCo's "
        "own speed tools read (e.g. python -m mujoco.mjx.testspeed --mjcf F.mjb).",
    )
    es.add_argument(
        "--task",
        choices=["ball_in_cup", "basketball", "basketball2d"],
        required=True,
        help="a built-in MuJoCo task",
    )
    es.add_argument(
        "--tau",
        type=float,
        nargs="+",
        required=True,
        help=f"{TAU_HELP}; several for a task of several parameters",
    )
    _add_task_flags(es, ("horizon", "physics", "impl"))
    es.add_argument("--out", required=True, help="the .mjb file")
    es.set_defaults(fn=cmd_export_scene, backend="c")


def _add_render(sub) -> None:
    re_ = sub.add_parser(
        "render",
        help=COMMANDS["render"],
        description="Renders the demo, a policy file, or the learned CSM of a study "
        "(--study DIR --seed I) at --tau.",
    )
    re_.add_argument(
        "--task",
        choices=["ball_in_cup", "basketball"],
        default=None,
        help="the task whose --policy to render (default: none; give --task, or "
        "--study, whose task the study names)",
    )
    re_.add_argument("--study", default=None, help="a study folder: render its CSM")
    re_.add_argument(
        "--seed", type=int, default=0, help="run index of --study (default: 0)"
    )
    re_.add_argument("--tau", type=float, required=True, help=TAU_HELP)
    re_.add_argument(
        "--policy",
        default="demo",
        help="with --task: 'demo' (the task's demonstration) or a .npy file of the "
        "policy's parameters (default: demo)",
    )
    re_.add_argument("--horizon", type=float, default=None, help=HORIZON_HELP)
    re_.add_argument(
        "--frames", type=int, default=8, help="frames in the filmstrip (default: 8)"
    )
    re_.add_argument("--out", required=True, help="output file; a .png beside it")
    re_.add_argument(
        "--allow-code",
        action="store_true",
        help="with --study: import and call the user task 'module:factory' its "
        "config.json names (a results folder never runs code otherwise)",
    )
    re_.set_defaults(fn=cmd_render)
