"""Tasks: MuJoCo MJX scenes (ball-in-a-cup, basketball) and an analytic toy task.

Any object that meets the ``Task`` protocol is a task too (``protocol``):
``load_task`` takes a built-in name, ``"package.module:factory"`` or an object.
"""

from __future__ import annotations

import os
from importlib import metadata
from numbers import Real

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


def make_task(name: str, backend: str = "mjx", impl: str | None = None, **kwargs):
    """Returns the task called ``name`` built with ``kwargs``.

    Args:
      name: ``ball_in_cup``, ``basketball``, ``basketball2d`` (basket
        distance x height, a 2-D task parameter) or ``toy``.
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

    Raises:
      ValueError: for an unknown name, backend or impl.
    """
    if not isinstance(name, str):
        raise TypeError(f"make_task: name must be a task name (str), got {name!r:.60}")
    if backend not in ("mjx", "c"):
        raise ValueError(f"backend must be 'mjx' or 'c', got {backend!r}")
    for k in ("horizon",):  # numbers a task takes (checked by range inside)
        v = kwargs.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, Real)):
            raise TypeError(f"make_task: {k} must be a number, got {v!r:.60}")
    if impl is not None:
        from aicsm_jax.tasks.scene import IMPLS, check_physics

        if impl not in IMPLS:
            raise ValueError(f"impl must be one of {list(IMPLS)}, got {impl!r}")
        if name == "toy":
            raise ValueError("impl applies to the MuJoCo tasks, not to 'toy'")
        kwargs["physics"] = {**check_physics(kwargs.get("physics")), "impl": impl}
    task = _make(name, **kwargs)
    if backend == "c":
        from aicsm_jax.tasks.c_backend import CTask

        return CTask(task)
    return task


def _make(name: str, **kwargs) -> Task:
    if name == "ball_in_cup":
        from aicsm_jax.tasks.ball_in_cup import BallInCup

        return BallInCup(**kwargs)
    if name == "basketball":
        from aicsm_jax.tasks.basketball import Basketball

        return Basketball(**kwargs)
    if name == "basketball2d":
        from aicsm_jax.tasks.basketball2d import Basketball2D

        return Basketball2D(**kwargs)
    if name == "toy":
        from aicsm_jax.tasks.toy import ToyTask

        return ToyTask(**kwargs)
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
    "load_recorded_task",
    "load_task",
    "make_task",
]
