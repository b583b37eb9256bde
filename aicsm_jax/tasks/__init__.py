"""Tasks: MuJoCo MJX scenes (ball-in-a-cup, basketball) and an analytic toy task.

Each built-in task's module holds its knobs as a frozen config dataclass with
``default_config()``; ``load(name, config, overrides)`` builds one (the
registry), ``make_task(name, **kwargs)`` is ``load`` with keyword overrides.

Any object that meets the ``Task`` protocol is a task too (``protocol``):
``load_task`` takes a built-in name, ``"package.module:factory"`` or an object.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib import metadata
from typing import Any

from aicsm_jax.tasks import protocol
from aicsm_jax.tasks.base import RolloutResult, check_inputs
from aicsm_jax.tasks.protocol import Task, TaskError, TaskValueError, check_task

TASK_NAMES = ("ball_in_cup", "basketball", "basketball2d", "toy")


def _check_mujoco_pair() -> None:
    """Raises ImportError unless mujoco and mujoco-mjx are the same release.

    mujoco-mjx reads MuJoCo's model structures and is released in step with
    mujoco, but its requirement (``mujoco>=X``) lets pip pair it with a newer
    mujoco. Reads package metadata only (no import of MJX). Setting
    ``AICSM_JAX_ALLOW_MUJOCO_MISMATCH=1`` skips the check.
    """
    try:
        mj, mjx = metadata.version("mujoco"), metadata.version("mujoco-mjx")
    except metadata.PackageNotFoundError:
        return  # a missing package fails at its own import, with its own message
    if mj.split("+")[0] == mjx.split("+")[0]:
        return
    if os.environ.get("AICSM_JAX_ALLOW_MUJOCO_MISMATCH") == "1":
        return
    raise ImportError(
        f"mujoco {mj} and mujoco-mjx {mjx} are not the same release; aicsm_jax "
        f'needs a matching pair: pip install "mujoco=={mjx}" "mujoco-mjx=={mjx}" '
        "(or set AICSM_JAX_ALLOW_MUJOCO_MISMATCH=1 to try this pair anyway)"
    )


_check_mujoco_pair()


def default_config(name: str):
    """The config the built-in task ``name`` is built with by default: a frozen
    dataclass (``BallInCupConfig``, ...) of its knobs, each documented there."""
    return _entry(name)[0]()


def load(name: str, config=None, overrides: Mapping[str, Any] | None = None) -> Task:
    """Returns the built-in task ``name`` built from ``config`` and ``overrides``.

    Args:
      name: ``ball_in_cup``, ``basketball``, ``basketball2d`` (basket
        distance x height, a 2-D task parameter) or ``toy``.
      config: the task's config (``default_config(name)``, or one made from it
        with ``dataclasses.replace``); None: the default.
      overrides: fields of the config to replace, e.g. ``{"horizon": 0.5,
        "backend": "c"}``. ``backend="c"`` wraps the task in
        ``c_backend.CTask`` (MuJoCo C through a callback; fast on a CPU).

    Raises:
      ValueError: an unknown name or a bad value of a field.
      TypeError: a config of another task, an unknown field, or a field of
        the wrong type.
    """
    default, cls = _entry(name)
    from aicsm_jax.tasks.task_config import resolve

    cfg = resolve(config, default, overrides)
    task = cls(cfg)
    if cfg.backend == "c":
        from aicsm_jax.tasks.c_backend import CTask

        return CTask(task)
    return task


def make_task(name: str, backend: str = "mjx", impl: str | None = None, **kwargs):
    """Returns the task called ``name`` built with ``kwargs`` (``load``'s
    overrides; what a study's spec records as its task keyword arguments).

    Args:
      name: as ``load``.
      backend: ``mjx`` (MuJoCo MJX in the JAX program; fast on a GPU) or ``c``
        (MuJoCo C through a callback; fast on a CPU), for the MuJoCo tasks.
        The default is ``mjx`` on every machine, so a study's spec names the
        same physics wherever it runs; on a machine without a GPU pass
        ``backend="c"`` (MJX there takes hours where C takes minutes), or
        ``aicsm_jax.task_options.default_backend(name)``, the rule the console
        script applies when no ``--backend`` is given.
      impl: MJX's implementation for the MuJoCo tasks: ``jax`` (MJX-JAX, the
        default) or ``warp`` (MuJoCo Warp behind MJX's API; an NVIDIA GPU and
        ``pip install 'aicsm-jax[warp]'``). Shorthand for ``physics={"impl":
        ...}``, merged into any ``physics`` given.
      kwargs: fields of the task's config (``default_config(name)``).

    Raises:
      ValueError: for an unknown name, backend or impl.
    """
    if not isinstance(name, str):
        raise TypeError(f"make_task: name must be a task name (str), got {name!r:.60}")
    overrides = dict(kwargs, backend=backend)
    if impl is not None:
        overrides["impl"] = impl
    return load(name, overrides=overrides)


def _entry(name: str):
    """(default_config, task class) of a built-in task, imported on first use."""
    if name == "ball_in_cup":
        from aicsm_jax.tasks import ball_in_cup as mod

        return mod.default_config, mod.BallInCup
    if name == "basketball":
        from aicsm_jax.tasks import basketball as mod

        return mod.default_config, mod.Basketball
    if name == "basketball2d":
        from aicsm_jax.tasks import basketball2d as mod

        return mod.default_config, mod.Basketball2D
    if name == "toy":
        from aicsm_jax.tasks import toy as mod

        return mod.default_config, mod.ToyTask
    raise ValueError(f"task must be one of {TASK_NAMES}, got {name!r}")


def load_task(task, **kwargs):
    """A checked task from a built-in name, ``"module:factory"`` or a task object.

    Args:
      task: see ``aicsm_jax.tasks.protocol``'s module doc.
      kwargs: the task's keyword arguments (``make_task``'s, or the factory's);
        none for a task object (it is built already).

    Raises:
      TaskValueError: an unknown name, a module that cannot be imported, a
        factory that is missing or fails, keyword arguments with a task
        object, a spec's record of a task object (it cannot be rebuilt).
      TaskTypeError / TaskValueError: an object that does not meet the protocol
        (``check_task``).
    """
    if isinstance(task, str):
        if protocol.is_factory(task):
            return protocol.from_factory(task, **kwargs)
        if task not in TASK_NAMES:
            raise TaskValueError(
                f"task must be one of {list(TASK_NAMES)} or 'package.module:factory', "
                f"got {task!r}"
            )
        return make_task(task, **kwargs)  # the built-in tasks, as before
    if isinstance(task, dict):
        raise TaskValueError(
            f"this study's spec records a task object ({task.get('type')} named "
            f"{task.get('name')!r}); run or resume it with that object: "
            "StudySpec(task=the_task, ...)"
        )
    if kwargs:
        raise TaskValueError(
            f"task_kwargs {sorted(kwargs)} go with a task name or "
            f"'module:factory'; {protocol._label(task)} is an object, built already"
        )
    check_task(task)
    return task


def load_recorded_task(task, kwargs: dict, *, allow_code: bool, where: str):
    """The task a stored study spec names (``where``: its config.json), built.

    A results folder never runs code by itself: a ``"module:factory"`` it names
    is imported only with ``allow_code`` (the user's consent, e.g. the command
    line's ``--allow-code``). Built-in names need nothing.

    Raises:
      TaskValueError: a factory without ``allow_code``, or what ``load_task``
        raises.
    """
    if protocol.is_factory(task) and not allow_code:
        raise TaskValueError(
            f"{where} names the user task {task!r}, whose module would be "
            "imported and run; a results folder never runs code on its own: "
            "pass --allow-code (allow_code=True) if you trust that module"
        )
    return load_task(task, **kwargs)


__all__ = [
    "TASK_NAMES",
    "RolloutResult",
    "Task",
    "TaskError",
    "check_inputs",
    "check_task",
    "default_config",
    "load",
    "load_recorded_task",
    "load_task",
    "make_task",
]
