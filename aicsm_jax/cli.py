"""The ``aicsm-jax`` console script: run, plot, export, rollout, render, experiment.

Stdout holds only each command's result (JSON, CSV, or the paths it wrote);
progress, notices and errors go to stderr. Errors a user can fix are one line
(``error: ...``, exit status 1), never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import sys
import typing
from pathlib import Path

from aicsm_jax import _flags
from aicsm_jax._cache import compile_cache

if typing.TYPE_CHECKING:
    import numpy as np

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

BACKEND_HELP = (
    "physics: MJX (fast on a GPU) or MuJoCo C (fast on a CPU) (default: mjx "
    "where JAX sees a GPU, c on a machine without one)"
)


def task_arg(text: str) -> str:
    """An argparse type: a built-in task name or ``package.module:factory``."""
    from aicsm_jax.task_options import task_arg as parse

    return parse(text)


# LearnerConfig fields whose flags predate the generated ones: the old name is
# kept (and shown first), the field's own name works too.
_LEGACY_FLAGS = {
    "n_updates": "--updates",
    "n_init_updates": "--init-updates",
    "n_rollouts": "--rollouts",
    "csm_kernel": "--kernel",
    "csm_selection": "--selection",
}


_derived_defaults = _flags.derived_defaults
docstring_attributes = _flags.docstring_attributes


def _fail(msg: str) -> typing.NoReturn:
    """Exits with status 1 and ``error: msg`` on stderr (a SystemExit carrying
    the message, so callers of ``main`` can read it)."""
    raise SystemExit(f"error: {msg}")


def _check_out(out: str | None, flag: str = "--out") -> None:
    """Refuses an empty ``--out`` (it would write into the current folder)."""
    if out is not None and not str(out).strip():
        _fail(f"{flag} must name a folder or file, got {out!r}")


def _check_not_study_file(out: str | None, flag: str = "--out") -> None:
    """Refuses an output file that is a study folder's own (its config,
    checkpoint, results, lock or log): no command overwrites those."""
    if out is None:
        return
    from aicsm_jax.io import FolderLock
    from aicsm_jax.study import STUDY_FILES

    path = Path(out)
    own = (*STUDY_FILES, FolderLock.NAME, "log.csv")
    if path.name in own and (path.parent / "config.json").exists():
        _fail(
            f"{flag} {out} is a file of the study in {path.parent}; name a file "
            "outside its own (config.json, checkpoint.npz, results.npz, log.csv)"
        )


def _os_error(e: OSError) -> str:
    from aicsm_jax.io import os_error_text

    return os_error_text(e)


def _finite(x: float) -> float | None:
    """A summary's number: None (JSON null) for NaN or inf."""
    import numpy as np

    x = float(x)
    return x if np.isfinite(x) else None


def _number_flags(args, flags: dict) -> None:
    """Refuses a numeric flag outside its range or not finite (one line).

    Args:
      flags: attribute -> (flag, low, low open?); None values are skipped.
    """
    import numpy as np

    for name, (flag, lo, open_lo) in flags.items():
        v = getattr(args, name, None)
        if v is None:
            continue
        if not np.isfinite(v):
            _fail(f"{flag} must be a finite number, got {v}")
        if lo is not None and (v <= lo if open_lo else v < lo):
            _fail(f"{flag} must be {'>' if open_lo else '>='} {lo}, got {v}")


# Signals that stop a command: a first Ctrl-C or SIGTERM raises
# KeyboardInterrupt where the program is; the signal is remembered, so that an
# interrupt something swallowed still ends the command with 128 + its number.
_SIGNALLED: list[int] = []
# While a command's extensions (JAX's, MuJoCo's) are imported, after parsing, a
# signal is only remembered: interrupting an extension's start can crash the
# interpreter. It takes effect once they are in.
_DEFERRED = [False]
# What a command imports first (under _DEFERRED); the others need JAX and MuJoCo.
_EXTENSIONS = {"plot": ("numpy", "matplotlib"), "export": ("numpy",)}


def _on_signal(signum, frame):
    _SIGNALLED.append(signum)
    if not _DEFERRED[0]:
        raise KeyboardInterrupt


def _unraisable(hook_args) -> None:
    """An interrupt raised where Python ignores exceptions (a gc callback, a
    ``__del__``) is sent again a moment later, so that it stops the command."""
    if isinstance(hook_args.exc_value, KeyboardInterrupt) and _SIGNALLED:
        import os
        import threading

        threading.Timer(0.05, os.kill, (os.getpid(), _SIGNALLED[0])).start()
        return
    sys.__unraisablehook__(hook_args)


def _catch_signals() -> None:
    import signal

    _SIGNALLED.clear()
    _PREVIOUS.clear()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            _PREVIOUS[sig] = signal.signal(sig, _on_signal)
        except ValueError:  # not the main thread: leave the handlers as they are
            return
    _PREVIOUS["unraisable"] = sys.unraisablehook
    sys.unraisablehook = _unraisable


_PREVIOUS: dict = {}


def _restore_signals() -> None:
    """The handlers ``main`` found (called in-process, it leaves them as they were)."""
    import signal

    for sig, handler in _PREVIOUS.items():
        if sig == "unraisable":
            sys.unraisablehook = handler
        else:
            signal.signal(sig, handler)
    _PREVIOUS.clear()


def _interrupt_status() -> int:
    import signal

    return 128 + (_SIGNALLED[0] if _SIGNALLED else signal.SIGINT)


def _version() -> str:
    import importlib.metadata as md

    from aicsm_jax._version import __version__

    def v(name):
        try:
            return md.version(name)
        except md.PackageNotFoundError:
            return "not installed"

    return (
        f"aicsm-jax {__version__} (jax {v('jax')}, jaxlib {v('jaxlib')}, "
        f"mujoco {v('mujoco')}, mujoco-mjx {v('mujoco-mjx')})"
    )


# -- LearnerConfig on the command line ---------------------------------------------
def _plain(text: str) -> str:
    return text.replace("``", "").replace("%", "%%")


def add_dataclass_flags(
    parser, name: str, rows: list[dict], legacy=None, several=()
) -> list[str]:
    """Adds one flag per field of a dataclass, from its rows of the flag table
    (``aicsm_jax._flags``: kind, choices, docstring, default), helped by its
    docstring, defaults shown; returns the fields.

    ``--field-name`` for every field (``legacy`` maps a field to an older flag
    that is kept as well); Literal types give choices, bools a
    ``--x/--no-x`` pair. A row with ``shown`` has a default that follows other
    flags (``_derived_defaults``): it parses to None. A field in ``several``
    with choices takes a comma-separated list of them and parses to a tuple
    (its default too).
    """
    legacy = legacy or {}
    group = parser.add_argument_group(f"{name} (every field)")
    names = []
    for row in rows:
        field = row["name"]
        flags = [f"--{field.replace('_', '-')}"]
        if field in legacy:
            flags.insert(0, legacy[field])
        kw: dict = {"dest": field}
        if row["kind"] == "choices":
            kw["choices"] = list(row["choices"])
            kw["type"] = str
        elif row["kind"] == "bool":
            kw["action"] = argparse.BooleanOptionalAction
        else:
            kw["type"] = {"int": int, "float": float, "str": str}[row["kind"]]
            kw["metavar"] = row["kind"].upper()
        if "shown" in row:
            shown = row["shown"]
            kw["default"] = None
        else:
            shown = row["default"]
            kw["default"] = row["default"]
        kw["help"] = f"{_plain(row['doc'])} (default: {shown})"
        if "choices" in kw and "metavar" not in kw:
            kw["metavar"] = "{" + ",".join(map(str, kw["choices"])) + "}"
        if field in several and "choices" in kw:
            kw["type"] = _comma_list(flags[-1], kw.pop("choices"))
            kw["metavar"] += "[,...]"
        group.add_argument(*flags, **kw)
        names.append(field)
    return names


def _comma_list(flag: str, choices: list):
    """An argparse type: ``a,b`` -> ``("a", "b")``, each one of ``choices``."""

    def parse(text: str) -> tuple:
        items = tuple(x.strip() for x in str(text).split(","))
        bad = [x for x in items if x not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"{flag} takes one or more of {choices}, comma-separated; got {text!r}"
            )
        return items

    return parse


# The parsed value of a LearnerConfig flag that was not given: it takes the
# --preset's value where the preset sets the field, else the flag's default.
# (Not a string: argparse would run a string default through the flag's type.)
_NOT_GIVEN = type("NotGiven", (), {"__repr__": lambda self: "<not given>"})()


def _apply_preset(args) -> None:
    """Replaces the LearnerConfig flags not given by the --preset's values (or
    the defaults); flags given explicitly override the preset."""
    from aicsm_jax.learners import LearnerConfig, preset_overrides

    name = getattr(args, "preset", None)
    try:
        over = preset_overrides(name, args.task) if name else {}
    except ValueError as e:
        _fail(str(e))
    for f in dataclasses.fields(LearnerConfig):
        if getattr(args, f.name, None) is not _NOT_GIVEN:
            continue
        if f.name in over:
            v = over[f.name]
        elif f.name in _derived_defaults():
            v = None
        else:
            v = f.default
        setattr(args, f.name, v)


def _learner_config(args):
    from aicsm_jax.learners import LearnerConfig

    _apply_preset(args)
    kw = {}
    derived = _derived_defaults()
    for f in dataclasses.fields(LearnerConfig):
        v = getattr(args, f.name)
        if f.name in derived and v is None:
            v = derived[f.name][1](args)
        if f.name == "learner":  # --learner active,random: a joint study
            v = v[0]
        kw[f.name] = v
    return LearnerConfig(**kw)


def _task_kwargs(args) -> dict:
    """``make_task`` keyword arguments of the task flags, by the one helper."""
    from aicsm_jax.task_options import TaskOptions, task_kwargs

    fields = dataclasses.fields(TaskOptions)  # a flag not given keeps its default
    names = [f.name for f in fields if getattr(args, f.name, None) is not None]
    # toy_params=None: the toy task's own default, as studies made before
    o = TaskOptions(toy_params=None, **{k: getattr(args, k) for k in names})
    try:
        return task_kwargs(args.task, o)
    except ValueError as e:
        _fail(str(e))


def _pick_backend(args) -> None:
    """Sets ``args.backend`` where no --backend was given: the one a resumed
    study ran with, else task_options' default_backend (MuJoCo C on a machine
    without a GPU, said on stderr)."""
    from aicsm_jax.task_options import default_backend

    if args.backend is not None:
        return
    recorded = _recorded_backend(args.out) if getattr(args, "resume", False) else None
    if recorded is not None:
        _check_recorded_task(args)
        args.backend = recorded
        return
    args.backend, note = default_backend(args.task)
    if note:
        print(note, file=sys.stderr)


def _check_recorded_task(args) -> None:
    """Refuses --resume of a folder that holds a study of another task (said
    as such, before the recorded backend meets a task it does not fit)."""
    from aicsm_jax.study import ResultsError, load_config

    folders = [Path(args.out), *sorted(Path(args.out).glob("*/config.json"))]
    for folder in folders:
        folder = folder.parent if folder.name == "config.json" else folder
        try:
            task = load_config(folder)["spec"].get("task")
        except ResultsError:
            continue
        if isinstance(task, str) and task != args.task:
            _fail(
                f"{folder} holds a study of another task ({task!r:.80}, not "
                f"{args.task!r}); resume it with that task's --task, or choose "
                "another folder"
            )
        return


def _recorded_backend(out: str) -> str | None:
    """The backend in the spec of the study (or a joint study's first part) in
    ``out``; None where there is none to read."""
    from aicsm_jax.study import ResultsError, load_config

    folders = [Path(out), *sorted(p.parent for p in Path(out).glob("*/config.json"))]
    for folder in folders:
        try:
            spec = load_config(folder)["spec"]
        except ResultsError:
            continue
        return (spec.get("task_kwargs") or {}).get("backend", "mjx")
    return None


def _make_task(name, kwargs: dict):
    from aicsm_jax.tasks import load_task

    try:
        return load_task(name, **kwargs)
    except (ValueError, TypeError) as e:
        _fail(str(e))


def _load_policy(task, spec: str) -> np.ndarray:
    """A policy from 'demo' or a .npy file of shape (n_params,), real numbers."""
    import numpy as np

    if spec == "demo":
        return np.asarray(task.demo_theta(), np.float32)
    path = Path(spec)
    expect = f"a .npy file of {task.n_params} real numbers (np.save)"
    if not path.is_file():
        _fail(f"--policy must be 'demo' or {expect}, got {spec!r}")
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic[:2] != b"PK" and magic != b"\x93NUMPY":
        what = "empty" if not magic else "not a NumPy file (no .npy header)"
        _fail(f"--policy {path} is {what}; expected {expect}")
    try:
        theta = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        _fail(f"--policy {path} is not {expect}: {e}")
    if not isinstance(theta, np.ndarray):  # an .npz archive
        theta.close()
        _fail(f"--policy {path} is an .npz archive; expected {expect}")
    if np.iscomplexobj(theta):
        _fail(f"--policy {path} holds complex numbers; expected {expect}")
    if not (
        np.issubdtype(theta.dtype, np.floating)
        or np.issubdtype(theta.dtype, np.integer)
    ):
        _fail(f"--policy {path} holds {theta.dtype} values; expected {expect}")
    if theta.shape != (task.n_params,):
        _fail(f"policy in {path} has shape {theta.shape}, expected ({task.n_params},)")
    return theta.astype(np.float32)


# -- commands ------------------------------------------------------------------------
def cmd_run(args) -> int:
    from aicsm_jax.analysis import km_median, updates_to_success
    from aicsm_jax.study import (
        DivergenceError,
        ResultsError,
        StudySpec,
        fingerprint,
        run_study,
    )
    from aicsm_jax.tasks import TaskError

    _check_out(args.out)
    _number_flags(args, {"horizon": ("--horizon", 0.0, True)})
    _pick_backend(args)
    try:
        cfg = _learner_config(args)
        spec = StudySpec(
            task=args.task,
            learner=cfg,
            n_seeds=args.seeds,
            seed=args.seed,
            chunk=args.chunk,
            task_kwargs=_task_kwargs(args),
            batch_mode=args.batch_mode or ("vmap" if args.backend == "c" else "auto"),
            learners=args.learner if len(args.learner) > 1 else (),
        )
        spec.check()
    except ValueError as e:
        _fail(str(e))
    log = _loggers(args, spec)
    if not args.no_compile_cache:
        compile_cache()
    try:
        hist = run_study(
            spec,
            args.out,
            resume=args.resume,
            force=args.force,
            progress=None if args.quiet else "bar",
            callback=log,
            allow_divergence=args.allow_divergence,
        )
    except (ResultsError, DivergenceError, ValueError, TaskError, MemoryError) as e:
        _fail(str(e))
    except OSError as e:
        _fail(f"cannot write the study into --out {args.out}: {_os_error(e)}")
    except KeyboardInterrupt:
        if spec.learners:
            _interrupted(*(Path(args.out) / k for k in spec.parts()))
        _interrupted(args.out)
    finally:
        log.close()

    def summary(hist, out, spec) -> dict:
        first = updates_to_success(hist["success_rate"])
        # Kaplan-Meier, as the experiments report it: a seed that never
        # succeeded is censored at the budget, not left out (None: beyond it)
        km = km_median(first, budget=hist["success_rate"].shape[1])
        return {
            "out": str(out),
            "fingerprint": fingerprint(spec),
            "final_sp_exp_mean": _finite(hist["sp_exp"][:, -1].mean()),
            "final_success_rate_mean": _finite(hist["success_rate"][:, -1].mean()),
            "seeds_all_success": km["n_succeeded"],
            "seeds": km["n"],
            "median_updates_to_all_success": km["median"],
            "median_updates_to_all_success_ci95": km["ci"],
            "divergence": _divergence_summary(hist, spec, out),
        }

    if spec.learners:  # a joint study: one summary per learner's folder
        msg = {
            k: summary(hist[k], Path(args.out) / k, part)
            for k, part in spec.parts().items()
        }
    else:
        msg = summary(hist, args.out, spec)
    print(json.dumps(msg, indent=2, allow_nan=False))
    return 0


def _divergence_summary(hist, spec, out) -> dict:
    """The run summary's diverged rollouts (``analysis.divergence_totals``), at
    the task parameters of the study's config."""
    from aicsm_jax.analysis import divergence_totals
    from aicsm_jax.study import load_config

    taus = load_config(out)["tau_values"]
    return divergence_totals(hist, spec.learner.n_rollouts, taus)


def _loggers(args, spec):
    """The ``--log`` loggers of a study (a missing extra: one line, exit 1)."""
    from aicsm_jax.loggers import LogFileError, Loggers, MissingExtraError

    try:
        names = [n for group in args.log for n in group]
        return Loggers.named(names, args.out, spec, resume=args.resume)
    except (MissingExtraError, LogFileError) as e:
        _fail(str(e))


def _interrupted(*outs) -> typing.NoReturn:
    import signal

    from aicsm_jax.study import ResultsError, load_config

    how = "stopped by SIGTERM" if _SIGNALLED[:1] == [signal.SIGTERM] else "interrupted"
    for out in outs:
        try:
            meta = load_config(out)
            done = f"{meta['updates_done']} of {meta['spec']['learner']['n_updates']}"
            print(
                f"{how}: {out} keeps its finished chunks ({done} policy "
                "updates); continue with the same command and --resume",
                file=sys.stderr,
            )
        except ResultsError:
            print(
                f"{how} before the first chunk was saved in {out}; start it again "
                "with the same command (add --force if --out holds files)",
                file=sys.stderr,
            )
    raise SystemExit(_interrupt_status())


def cmd_plot(args) -> int:
    from aicsm_jax.plots import plot_studies
    from aicsm_jax.study import ResultsError, load_results

    _check_out(args.out)
    try:
        results = [load_results(d, allow_incomplete=args.partial) for d in args.dirs]
    except ResultsError as e:
        _fail(str(e))
    out = args.out or args.dirs[0]
    try:
        paths = plot_studies(results, out, metric=args.metric, units=_units(results))
    except OSError as e:
        _fail(f"cannot write the figures into {out}: {_os_error(e)}")
    for p in paths:
        print(p)
    return 0


def _units(results: list[dict]) -> str | None:
    """The task parameter's unit of a user task's studies, for the figures'
    labels: what the study recorded (``task_units`` of its config); None for
    a built-in task (plots knows them) or a study that recorded none (its
    factory is never imported to ask: a results folder runs no code)."""
    from aicsm_jax.tasks import TASK_NAMES, protocol

    meta = results[0]["meta"]
    spec = meta["spec"]
    if isinstance(spec["task"], str) and spec["task"] in TASK_NAMES:
        return None
    if isinstance(meta.get("task_units"), str):
        return meta["task_units"][:40]
    if protocol.is_factory(spec["task"]):
        # A results folder never runs code (tasks.load_recorded_task's gate):
        # a user task's figures go without units rather than import its module.
        print(
            f"note: the labels carry no units: the study's task {spec['task']!r} "
            "is user code, which plot does not import",
            file=sys.stderr,
        )
    return None


def cmd_export(args) -> int:
    from aicsm_jax import export
    from aicsm_jax.study import ResultsError, load_results

    _check_out(args.out)
    _check_not_study_file(args.out)
    try:
        results = [load_results(d, allow_incomplete=args.partial) for d in args.dirs]
    except ResultsError as e:
        _fail(str(e))
    try:
        heads = [",".join(export.columns(r)) for r in results]
    except ValueError as e:
        _fail(str(e))
    other = next((i for i, h in enumerate(heads) if h != heads[0]), None)
    if other is not None:  # one CSV has one header: tau of one dimension
        _fail(
            "cannot export these studies into one CSV: their columns differ "
            f"({args.dirs[0]}: {heads[0]}; {args.dirs[other]}: {heads[other]}); "
            "export them one at a time"
        )
    parts = [export.to_csv(r) for r in results]
    text = parts[0] + "".join(p.split("\n", 1)[1] for p in parts[1:])
    if args.out is None:
        try:
            sys.stdout.write(text)
            sys.stdout.flush()
        except BrokenPipeError:  # e.g. `| head`: the reader has all it wanted
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    from aicsm_jax.io import write_text

    try:
        write_text(args.out, text)
    except OSError as e:
        _fail(f"cannot write --out {args.out}: {_os_error(e)}")
    print(args.out)
    return 0


def cmd_rollout(args) -> int:
    import numpy as np

    from aicsm_jax.machine import check_rollout
    from aicsm_jax.tasks import base, protocol

    _number_flags(args, {"horizon": ("--horizon", 0.0, True)})
    _pick_backend(args)
    task = _make_task(args.task, _task_kwargs(args))
    theta = _load_policy(task, args.policy)
    try:
        check_rollout(task)
        res = base.rollout(task, theta[None], np.array([args.tau], np.float32))
    except (ValueError, MemoryError) as e:
        _fail(str(e))
    out = {k: np.asarray(getattr(res, k))[0].item() for k in protocol.RESULT_FIELDS}
    out.update(task=args.task, tau=args.tau, policy=args.policy)
    from aicsm_jax.io import dumps

    print(dumps(out, indent=2))
    return 0


def cmd_export_scene(args) -> int:
    """Writes the compiled MjModel of a task at one task parameter (``.mjb``)."""
    import numpy as np

    if args.task not in ("ball_in_cup", "basketball", "basketball2d"):
        _fail(f"--task must be a MuJoCo task, got {args.task!r}")
    out = Path(args.out)
    if out.suffix != ".mjb":
        _fail(f"--out must name a .mjb file, got {args.out!r}")
    if out.is_symlink() or out.is_dir():
        _fail(f"--out {args.out!r} is a link or a folder; name a new file")
    task = _make_task(args.task, _task_kwargs(args))
    grid = np.asarray(task.tau_values)
    dims = 1 if grid.ndim == 1 else grid.shape[1]
    if len(args.tau) != dims:
        _fail(
            f"--tau takes {dims} number{'s' if dims > 1 else ''} for {args.task} "
            f"(its task parameter has {dims} dimension{'s' if dims > 1 else ''}), "
            f"got {len(args.tau)}: {args.tau}"
        )
    tau = np.asarray(args.tau if len(args.tau) > 1 else args.tau[0], np.float32)
    try:
        from aicsm_jax.tasks.base import check_inputs

        check_inputs(task, task.demo_theta(), tau)
    except ValueError as e:
        _fail(str(e))
    import mujoco

    from aicsm_jax.io import atomic_write

    m = task.c_model(args.tau[0] if len(args.tau) == 1 else tuple(args.tau))
    buf = np.empty(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    try:
        atomic_write(out, lambda f: f.write(buf.tobytes()), "wb")
    except OSError as e:
        _fail(f"cannot write --out {args.out}: {_os_error(e)}")
    print(
        json.dumps(
            {
                "out": str(out),
                "task": args.task,
                "tau": args.tau,
                "physics": task.physics,
                "timestep": m.opt.timestep,
                "bytes": int(buf.size),
            }
        )
    )
    return 0


def cmd_render(args) -> int:
    import numpy as np

    if args.frames < 1:
        _fail(f"--frames must be >= 1, got {args.frames}")
    _check_out(args.out)
    _number_flags(
        args, {"horizon": ("--horizon", 0.0, True), "tau": ("--tau", None, False)}
    )
    if (args.study is None) == (args.task is None):
        _fail("give --task (with --policy) or --study (with --seed)")
    if args.allow_code and args.study is None:
        _fail("--allow-code goes with --study (a --task is named by you already)")
    if args.study is not None:
        task, theta = _study_policy(args)
    else:
        task = _make_task(args.task, _task_kwargs(args))
        theta = _load_policy(task, args.policy)
    from aicsm_jax import render
    from aicsm_jax.tasks import protocol
    from aicsm_jax.tasks.base import check_inputs

    try:
        protocol.require(task, RENDER_NEEDS, "rendering")
        check_inputs(task, theta[None], np.array([args.tau], np.float32))
        paths = render.render_task(
            task, theta, args.tau, args.out, n_frames=args.frames, progress=True
        )
    except (ValueError, RuntimeError, protocol.TaskError, MemoryError) as e:
        _fail(str(e))
    except OSError as e:
        _fail(f"cannot write --out {args.out}: {_os_error(e)}")
    for p in paths:
        print(p)
    return 0


# What render.render_task uses of a task (optional capabilities, not protocol).
RENDER_NEEDS = ("qpos_trajectory", "c_model|mj_model", "rollout_c")


def _study_policy(args):
    """(task, theta) of the learned CSM of ``--study`` at ``--tau``."""
    from aicsm_jax import export
    from aicsm_jax.study import ResultsError, StudySpec, load_results

    if args.policy != "demo":
        _fail("--policy does not go with --study (the study's CSM gives the policy)")
    try:
        res = load_results(args.study, allow_incomplete=True)
    except ResultsError as e:
        _fail(str(e))
    spec = StudySpec.from_json(res["meta"]["spec"])
    if spec.task == "toy":
        _fail("the study's task is 'toy', which has no scene to render")
    if isinstance(spec.task, dict):
        _fail(
            f"the study ran a task object ({spec.task_name!r}), which the command "
            "line cannot rebuild; render it from Python (aicsm_jax.render)"
        )
    kw = {k: v for k, v in spec.task_kwargs.items() if k != "backend"}
    if args.horizon is not None:
        kw["horizon"] = args.horizon
    from aicsm_jax.tasks import load_recorded_task

    try:
        task = load_recorded_task(
            spec.task,
            kw,
            allow_code=args.allow_code,
            where=f"{args.study}/config.json",
        )
    except (ValueError, TypeError) as e:
        _fail(str(e))
    try:
        theta = export.csm_policy(res, args.seed, args.tau, task=task)
    except ValueError as e:
        _fail(str(e))
    return task, theta


def _add_physics_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--physics",
        choices=_flags.table()["physics_presets"],
        default=None,
        help="solver settings of the scene (docs/scenes.md) (default: the scene's)",
    )
    _add_impl_flag(p)


def _add_impl_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--impl",
        choices=_flags.table()["impls"],
        default=None,
        help="MJX's implementation: jax (MJX-JAX) or warp (MuJoCo Warp, NVIDIA "
        "GPUs, pip install -e '.[warp]') (default: jax)",
    )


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


def _top_parser() -> tuple[argparse.ArgumentParser, typing.Any]:
    """The parser without any subcommand's flags: ``--version``, ``--help``."""
    p = argparse.ArgumentParser(
        prog="aicsm-jax",
        description="Active incremental learning of a contextual skill model (JAX + MJX).",
    )
    p.add_argument("--version", action="version", version=_version())
    return p, p.add_subparsers(dest="cmd", required=True)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The console script's parser; with ``only`` a command, the experiments'
    subcommands are left out unless it is ``experiment``.

    It imports neither JAX nor the modules that define the flags: their fields
    come from the flag table (``aicsm_jax._flags``).
    """
    p, sub = _top_parser()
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
    r.add_argument("--seeds", type=int, default=2, help="independent runs (default: 2)")
    r.add_argument(
        "--seed", type=int, default=0, help="base seed, in [0, 2**32) (default: 0)"
    )
    r.add_argument("--horizon", type=float, default=None, help=HORIZON_HELP)
    r.add_argument(
        "--chunk", type=int, default=5, help="updates per checkpoint (default: 5)"
    )
    r.add_argument(
        "--batch-mode",
        choices=["auto", "vmap", "map"],
        default=None,
        help="seeds per device: vmap (GPU, and with --backend c), map (CPU)",
    )
    r.add_argument(
        "--backend",
        choices=["mjx", "c"],
        default=None,
        help=BACKEND_HELP,
    )
    _add_physics_flag(r)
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
    r.add_argument(
        "--allow-divergence",
        action="store_true",
        help="go on where more than the share of one update's rollouts that "
        'docs/design.md sets ("Diverged rollouts") diverged; by default the '
        "study stops there",
    )
    r.add_argument(
        "--log",
        action="append",
        type=_comma_list("--log", LOGGERS),
        default=[],
        metavar="|".join(LOGGERS),
        help="also log every update: csv (OUT/log.csv), tensorboard "
        "(OUT/tensorboard/, needs the tensorboard extra), wandb (needs the wandb "
        "extra; WANDB_MODE=offline keeps it on disk); repeatable or comma-separated",
    )
    names = add_dataclass_flags(
        r,
        "LearnerConfig",
        _flags.table()["learner_config"],
        _LEGACY_FLAGS,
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
    r.set_defaults(fn=cmd_run, **dict.fromkeys(given, _NOT_GIVEN))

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

    ro = sub.add_parser("rollout", help=COMMANDS["rollout"])
    ro.add_argument("--task", type=task_arg, required=True, help=TASK_HELP)
    ro.add_argument("--tau", type=float, required=True, help=TAU_HELP)
    ro.add_argument(
        "--policy",
        default="demo",
        help="'demo' (the task's demonstration) or a .npy file of the policy's "
        "parameters (default: demo)",
    )
    ro.add_argument("--horizon", type=float, default=None, help=HORIZON_HELP)
    ro.add_argument("--backend", choices=["mjx", "c"], default=None, help=BACKEND_HELP)
    _add_physics_flag(ro)
    ro.set_defaults(fn=cmd_rollout)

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
    es.add_argument("--horizon", type=float, default=None, help=HORIZON_HELP)
    _add_physics_flag(es)
    es.add_argument("--out", required=True, help="the .mjb file")
    es.set_defaults(fn=cmd_export_scene, backend="c")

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

    if only in (None, "experiment"):
        from aicsm_jax.experiments import cli as experiments_cli

        # aicsm-jax experiment NAME ...
        experiments_cli.add_parser(sub, COMMANDS["experiment"])
    else:
        sub.add_parser("experiment", help=COMMANDS["experiment"])
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if a in COMMANDS), None)
    if command is None:  # --version, --help or a usage error: no JAX imported
        p, sub = _top_parser()
        for name, text in COMMANDS.items():
            sub.add_parser(name, help=text)
        p.parse_args(argv)  # exits: no command was given
    _catch_signals()
    args = None
    try:
        # A signal while parsing (a task flag's check may import JAX) or while
        # the extensions are imported is only remembered, then stops the
        # command once they are in: interrupting an import can crash it.
        _DEFERRED[0] = True
        try:
            parsed = build_parser().parse_args(argv)  # --help exits here: no JAX
            _check_environment()  # before the command's MuJoCo or JAX
            for name in _EXTENSIONS.get(command, ("jax", "mujoco")):
                importlib.import_module(name)
        finally:
            _DEFERRED[0] = False
        if _SIGNALLED:
            raise KeyboardInterrupt
        args = parsed
        if getattr(args, "impl", None) == "warp":
            print(WARP_NOTE, file=sys.stderr)
        rc = args.fn(args)
    except (KeyboardInterrupt, Exception):
        # After a signal, whatever comes up is its consequence (an extension
        # being imported turns it into an ImportError): not a traceback.
        if not _SIGNALLED:
            raise
        print(
            "interrupted" + ("; nothing was written" if args is None else ""),
            file=sys.stderr,
        )
        return _interrupt_status()
    finally:
        if _SIGNALLED:  # stopping: a second Ctrl-C must not print a traceback
            _ignore_signals()
        else:
            _restore_signals()
    if _SIGNALLED:  # an interrupt that something caught: never a silent rc 0
        print("interrupted", file=sys.stderr)
        return _interrupt_status()
    return rc


# MuJoCo's accepted MUJOCO_GL values on Linux (mujoco/rendering/classic/gl_context)
_MUJOCO_GL = ("", "egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true")
_MUJOCO_GL += ("1", "disable", "disabled", "off", "false", "0")
_TRUE = ("1", "true", "yes", "on", "t", "y")


def _check_environment() -> None:
    """Refuses, in one line and before anything is written, environment
    settings the package cannot run under: JAX_ENABLE_X64 (everything is
    float32: the studies, their fingerprints and the compiled loops), an
    invalid MUJOCO_GL (MuJoCo refuses to import), a JAX_PLATFORMS that JAX
    cannot start (e.g. cuda on a machine without a GPU)."""
    import os

    x64 = os.environ.get("JAX_ENABLE_X64", "").strip().lower()
    if x64 in _TRUE:
        _fail(
            f"JAX_ENABLE_X64={os.environ['JAX_ENABLE_X64']} is set; aicsm_jax runs "
            "in float32 (its studies and fingerprints assume it): unset it"
        )
    gl = os.environ.get("MUJOCO_GL", "").strip().lower()
    if gl not in _MUJOCO_GL:
        _fail(
            f"MUJOCO_GL={os.environ['MUJOCO_GL']} is not a value MuJoCo accepts: "
            "use egl, osmesa or glfw, or unset it"
        )
    platforms = os.environ.get("JAX_PLATFORMS", "").strip().lower()
    if platforms and set(platforms.split(",")) - {"cpu"}:
        import jax

        try:
            jax.devices()
        except Exception as e:  # noqa: BLE001 - JAX raises many kinds here
            why = (str(e).strip().splitlines() or [type(e).__name__])[0][:200]
            _fail(
                f"JAX_PLATFORMS={os.environ['JAX_PLATFORMS']} but JAX cannot start "
                f"it ({why}); unset JAX_PLATFORMS or set JAX_PLATFORMS=cpu on "
                "this machine"
            )


def _ignore_signals() -> None:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:
            return


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
