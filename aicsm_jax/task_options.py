"""The task options every command shares: which task, its physics, its seed.

``TaskOptions`` (the fields every experiment's options have), ``task_kwargs``
(the one translation of task options, or parsed flags with those names, into
``make_task`` keyword arguments), ``task_arg`` (the ``--task`` flag's type)
and ``default_backend`` (the physics a command picks when none is asked for).
The console script (``aicsm_jax.cli``) and the experiments
(``aicsm_jax.experiments``) both build on this module; it imports neither, and
imports ``aicsm_jax.tasks`` only when a function needs it, so building a parser
does not import JAX.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Literal

from aicsm_jax import _validate

BatchMode = Literal["auto", "vmap", "map"]
Backend = Literal["mjx", "c"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class TaskOptions:
    """Options of every experiment: the task and how its physics runs.

    Their flags (``--seed``, ``--horizon``, ...) are made from these fields and
    this docstring by ``aicsm_jax._flags``, for ``aicsm-jax run`` and the
    experiments alike.

    Attributes:
      seed: base seed, in [0, 2**32); seed i's key is fold_in(PRNGKey(seed), i).
      horizon: episode length, seconds (None: the task's own).
      batch_mode: worlds per device: vmap (GPU, and with --backend c), map
        (CPU) or auto.
      backend: physics: MJX (fast on a GPU) or MuJoCo C through a callback
        (fast on a CPU).
      physics: solver settings of the scene (docs/scenes.md): a
        ``scene.PHYSICS_PRESETS`` name or a dict of ``PHYSICS_KEYS`` overrides
        (None: the scene files' own).
      impl: MJX's implementation: jax (MJX-JAX) or warp (MuJoCo Warp, NVIDIA
        GPUs, pip install -e '.[warp]') (None: jax).
      toy_params: policy size of the toy task (None: its default).
      preset: the learners' named preset (``LearnerConfig.preset``,
        docs/design.md; None: the defaults); the experiment's own settings
        (rollouts, Delta, ...) and variants go on top.
    """

    seed: int = 0
    horizon: float | None = None
    batch_mode: BatchMode = "auto"
    backend: Backend = "mjx"
    physics: str | dict | None = None
    impl: str | None = None
    toy_params: int | None = 4
    preset: str | None = None

    def __post_init__(self) -> None:
        check_numbers(self)


def check_numbers(o: TaskOptions) -> None:
    """Raises ValueError, naming the field, for a seed outside 32 bits, a
    horizon that is not a finite number > 0 or a toy size outside [1, 2**31):
    the one check of these numbers, whether they come from flags or code."""
    _validate.within("seed", o.seed, 0, 2**32 - 1)
    if o.horizon is not None:
        _validate.finite("horizon", o.horizon, 0, strict=True)
    if o.toy_params is not None:
        _validate.within("toy_params", o.toy_params, 1, _validate.INT32_MAX)


def task_kwargs(name: str, o) -> dict:
    """The ``make_task`` keyword arguments of the task options ``o``.

    Args:
      name: the task's name (a user task's ``module:factory`` gets those of a
        MuJoCo task: ``horizon``, ``physics``, ``backend`` where given).
      o: ``TaskOptions`` or anything with its fields (``horizon``, ``backend``,
        ``physics``, ``toy_params``), e.g. parsed command-line flags.

    The experiments' toy task (``toy_params`` set) sits on ball-in-a-cup's grid
    29..43 cm with tau0 = 35 cm; with ``toy_params=None`` it is the toy task's
    own default. The toy task has no horizon or solver; a backend other than
    MJX is passed on (``make_task`` refuses it for the toy task). ``physics``
    is resolved to its overrides (a preset name becomes its dict) and left out
    when there are none, so a study's spec names the settings it ran with.

    Raises:
      ValueError: for an unknown physics preset or setting.
    """
    from aicsm_jax.tasks import scene

    if name == "toy":
        kw = {}
        if o.toy_params is not None:
            kw = {"n_params": int(o.toy_params), "tau0": 35.0}
    else:
        kw = {} if o.horizon is None else {"horizon": float(o.horizon)}
        physics = scene.check_physics(o.physics)
        impl = getattr(o, "impl", None)
        if impl is not None:
            physics = scene.check_physics({**physics, "impl": impl})
        if physics:
            kw["physics"] = physics
    if o.backend != "mjx":
        kw["backend"] = o.backend
    return kw


def task_arg(text: str) -> str:
    """An argparse type: a built-in task name or ``package.module:factory``."""
    from aicsm_jax.tasks import TASK_NAMES, protocol

    if text in TASK_NAMES:
        return text
    if protocol.is_factory(text):
        try:
            protocol.check_factory_name(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text
    raise argparse.ArgumentTypeError(
        f"task must be one of {list(TASK_NAMES)} or 'package.module:factory', "
        f"got {text!r}"
    )


def default_backend(name: str) -> tuple[str, str | None]:
    """The physics backend of task ``name`` when none is asked for, and why.

    MJX where JAX sees an accelerator; on a machine without one, MuJoCo C
    (``c``), which runs a CPU study in minutes where MJX needs hours. The toy
    task and user tasks have no backend choice: ``mjx`` (nothing is passed).

    Returns:
      (backend, note): ``note`` is one line for stderr when the choice is not
      the ``make_task`` default, else None.
    """
    from aicsm_jax.tasks import TASK_NAMES

    if name not in TASK_NAMES or name == "toy":
        return "mjx", None
    import jax

    if jax.default_backend() != "cpu":
        return "mjx", None
    return "c", (
        "no GPU found: physics on MuJoCo C (--backend c, fast on a CPU); "
        "pass --backend mjx for MJX"
    )
