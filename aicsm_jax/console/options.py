"""Parsed flags -> the library's configs: ``LearnerConfig`` (with its
``--preset``), the task's ``make_task`` keyword arguments, the physics backend,
a policy file.

The one translation of ``run``'s, ``rollout``'s and ``render``'s flags; the
dataclasses validate what they hold, and a refusal is one line (``fail``).
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path

from aicsm_jax import _flags
from aicsm_jax.console.errors import fail

if typing.TYPE_CHECKING:
    import numpy as np

# The parsed value of a LearnerConfig flag that was not given: it takes the
# --preset's value where the preset sets the field, else the flag's default.
# (Not a string: argparse would run a string default through the flag's type.)
NOT_GIVEN = type("NotGiven", (), {"__repr__": lambda self: "<not given>"})()


def apply_preset(args) -> None:
    """Replaces the LearnerConfig flags not given by the --preset's values (or
    the defaults); flags given explicitly override the preset."""
    from aicsm_jax.learners import LearnerConfig, preset_overrides

    name = getattr(args, "preset", None)
    try:
        over = preset_overrides(name, args.task) if name else {}
    except ValueError as e:
        fail(str(e))
    for f in dataclasses.fields(LearnerConfig):
        if getattr(args, f.name, None) is not NOT_GIVEN:
            continue
        if f.name in over:
            v = over[f.name]
        elif f.name in _flags.derived_defaults():
            v = None
        else:
            v = f.default
        setattr(args, f.name, v)


def learner_config(args):
    """The ``LearnerConfig`` of ``run``'s flags: the --preset's values under
    the flags given, derived defaults (``n_best``) filled in."""
    from aicsm_jax.learners import LearnerConfig

    apply_preset(args)
    kw = {}
    derived = _flags.derived_defaults()
    for f in dataclasses.fields(LearnerConfig):
        v = getattr(args, f.name)
        if f.name in derived and v is None:
            v = derived[f.name][1](args)
        if f.name == "learner":  # --learner active,random: a joint study
            v = v[0]
        kw[f.name] = v
    return LearnerConfig(**kw)


def check_task_flags(args, names: tuple[str, ...] | None = None) -> None:
    """Refuses, in one line naming the flag, task flags that ``TaskOptions``
    refuses (its ``check_numbers``: the one place these numbers are checked).

    Args:
      names: the TaskOptions fields that are task flags of this command
        (default: every one it has).
    """
    from aicsm_jax.task_options import TaskOptions

    fields = [f.name for f in dataclasses.fields(TaskOptions)]
    given = {
        name: getattr(args, name)
        for name in (fields if names is None else names)
        if getattr(args, name, None) is not None
    }
    try:
        TaskOptions(**given)
    except ValueError as e:
        fail(_flags.flag_error(str(e), fields))


def task_kwargs(args) -> dict:
    """``make_task`` keyword arguments of the task flags, by the one helper."""
    from aicsm_jax import task_options

    # the fields that reach make_task; a flag not given keeps its default
    fields = ("horizon", "backend", "physics", "impl", "toy_params")
    given = {k: getattr(args, k) for k in fields if getattr(args, k, None) is not None}
    try:
        # toy_params=None: the toy task's own default, as studies made before
        o = task_options.TaskOptions(**{"toy_params": None, **given})
    except ValueError as e:
        fail(_flags.flag_error(str(e), fields))
    try:
        return task_options.task_kwargs(args.task, o)
    except ValueError as e:
        fail(str(e))


def pick_backend(args) -> None:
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
            fail(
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


def make_task(name, kwargs: dict):
    from aicsm_jax.tasks import load_task

    try:
        return load_task(name, **kwargs)
    except (ValueError, TypeError) as e:
        fail(str(e))


def load_policy(task, spec: str) -> np.ndarray:
    """A policy from 'demo' or a .npy file of shape (n_params,), real numbers."""
    import numpy as np

    if spec == "demo":
        return np.asarray(task.demo_theta(), np.float32)
    path = Path(spec)
    expect = f"a .npy file of {task.n_params} real numbers (np.save)"
    if not path.is_file():
        fail(f"--policy must be 'demo' or {expect}, got {spec!r}")
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic[:2] != b"PK" and magic != b"\x93NUMPY":
        what = "empty" if not magic else "not a NumPy file (no .npy header)"
        fail(f"--policy {path} is {what}; expected {expect}")
    try:
        theta = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        fail(f"--policy {path} is not {expect}: {e}")
    if not isinstance(theta, np.ndarray):  # an .npz archive
        theta.close()
        fail(f"--policy {path} is an .npz archive; expected {expect}")
    if np.iscomplexobj(theta):
        fail(f"--policy {path} holds complex numbers; expected {expect}")
    if not (
        np.issubdtype(theta.dtype, np.floating)
        or np.issubdtype(theta.dtype, np.integer)
    ):
        fail(f"--policy {path} holds {theta.dtype} values; expected {expect}")
    if theta.shape != (task.n_params,):
        fail(f"policy in {path} has shape {theta.shape}, expected ({task.n_params},)")
    return theta.astype(np.float32)
