"""What a task must provide to be learned, how a study names one, and the check.

The learners, ``run_study``, the experiments and the command line use a task
only through the attributes below (``Task``); any object that has them is a
task, a subclass of nothing. ``check_task`` says which attribute is missing or
has the wrong shape, before anything runs. ``aicsm_jax.tasks.load_task`` (above
the built-in tasks, which it builds; this module imports none of them) turns
what a study spec or a ``--task`` flag holds into a checked task:

- a built-in name (``ball_in_cup``, ``basketball``, ``toy``): ``make_task``;
- ``"package.module:factory"``: the module is imported (the current folder is
  appended to ``sys.path`` first, so ``examples.reach_task:make_task`` works
  from the repository root), ``factory(**task_kwargs)`` is called and its
  result checked;
- a task object: checked and used as it is.

Required (``Task``):

- ``name`` (str), ``units`` (str: the task parameter's unit, for labels);
- ``n_params`` (int >= 1): the size P of a policy parameter vector;
- ``tau_values``: the evaluation grid, (K,) for a scalar task parameter or
  (K, k) for a k-vector; ``tau_low``, ``tau_high``: the admissible range
  (scalars, or (k,) for a vector); ``tau0``: the initial task parameter, one of
  the grid's points;
- ``demo_theta() -> (P,)``: the start policy (the demonstration);
  ``exploration_std() -> (P,)``: PoWER's exploration std, finite and >= 0;
- ``evaluate(thetas (n, P), taus (n,) or (n, k)) -> result``: pure, traceable
  by ``jax.jit``/``vmap``/``scan`` and batched; ``result`` is a pytree (a
  NamedTuple such as ``base.RolloutResult``) with the fields
  ``reward_exp`` (eq. 41 form, in [0, 1]), ``reward_lin`` (eq. 44 form, <= 0),
  ``distance`` (m), ``success`` (bool) and ``diverged`` (bool), each (n,)
  (``base.RolloutResult``; ``base.rewards_from`` computes both rewards).

Optional capabilities, used where present: ``rollout`` (an eager, checked
``evaluate``; ``base.rollout`` falls back to ``check_inputs`` and a jitted
``evaluate``), ``config()`` (a JSON dict recorded in a study's spec, see
``spec_record``), and the built-in MuJoCo tasks' ``rollout_c``,
``qpos_trajectory``, ``mj_model``/``c_model`` (rendering) and ``n_control``,
``n_substeps`` (the experiments' time model). Code that needs one of these
calls ``require`` first, which names what is missing.
"""

from __future__ import annotations

import importlib
import os
import sys
from numbers import Integral
from typing import Any, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax._types import Array

RESULT_FIELDS = ("reward_exp", "reward_lin", "distance", "success", "diverged")
_FLOAT_FIELDS = ("reward_exp", "reward_lin", "distance")
_BOOL_FIELDS = ("success", "diverged")
REQUIRED = (
    "name",
    "units",
    "n_params",
    "tau_values",
    "tau_low",
    "tau_high",
    "tau0",
    "demo_theta",
    "exploration_std",
    "evaluate",
)
_WHAT = {
    "name": "a str",
    "units": "a str, the task parameter's unit",
    "n_params": "an int, the policy size P",
    "tau_values": "the (K,) or (K, k) grid of task parameters",
    "tau_low": "the lower end of the task parameter's range",
    "tau_high": "the upper end of the task parameter's range",
    "tau0": "the initial task parameter, a point of tau_values",
    "demo_theta": "a method returning the (P,) start policy",
    "exploration_std": "a method returning the (P,) exploration std",
    "evaluate": "a pure method (thetas (n, P), taus (n,)) -> result",
}
_CHECK_BATCH = 2  # worlds of the traced (never run) call of evaluate


class TaskError(Exception):
    """A task that does not meet the protocol, or cannot be loaded."""


class TaskTypeError(TaskError, TypeError):
    """A missing attribute, or one of the wrong type."""


class TaskValueError(TaskError, ValueError):
    """An attribute of the wrong shape or value; an unknown task name."""


@runtime_checkable
class Task(Protocol):
    """The protocol (module doc): what the learners and studies use of a task."""

    name: str
    units: str
    n_params: int
    tau_values: np.ndarray  # (K,) or (K, k)
    tau_low: Any  # float, or (k,)
    tau_high: Any  # float, or (k,)
    tau0: Any  # float, or (k,)

    def demo_theta(self) -> np.ndarray:
        """(P,) the start policy."""
        ...

    def exploration_std(self) -> np.ndarray:
        """(P,) PoWER's exploration std."""
        ...

    def evaluate(self, thetas: Array, taus: Array) -> Any:
        """Pure, batched: (n, P), (n,) or (n, k) -> result with RESULT_FIELDS (n,)."""
        ...


def _label(task) -> str:
    name = getattr(task, "name", None)
    return f"task {name!r}" if isinstance(name, str) else f"task {type(task).__name__}"


def _tau_part(task, attr: str, k: int | None) -> np.ndarray:
    """``task.attr`` as a float array of the shape a task parameter has."""
    v = getattr(task, attr)
    want = "a real number" if k is None else f"a real number or shape ({k},)"
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise TaskTypeError(
            f"{_label(task)}: {attr} must be {want}, got {v!r}"
        ) from None
    if k is None and a.shape != ():
        raise TaskValueError(
            f"{_label(task)}: {attr} must be a real number (tau_values is (K,)), "
            f"got shape {a.shape}"
        )
    if k is not None and a.shape not in ((), (k,)):
        raise TaskValueError(
            f"{_label(task)}: {attr} must have shape ({k},) (tau_values is "
            f"(K, {k})), got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise TaskValueError(f"{_label(task)}: {attr} must be finite, got {v!r}")
    return a if k is None else np.broadcast_to(a, (k,))


def _policy_vector(task, attr: str, n_params: int) -> np.ndarray:
    try:
        v = getattr(task, attr)()
    except Exception as e:
        raise TaskTypeError(
            f"{_label(task)}: {attr}() failed: {type(e).__name__}: {e}"
        ) from e
    a = np.asarray(v)
    if a.shape != (n_params,):
        raise TaskValueError(
            f"{_label(task)}: {attr}() must return shape ({n_params},) "
            f"(n_params), got shape {a.shape}"
        )
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise TaskTypeError(
            f"{_label(task)}: {attr}() must return real numbers, got dtype {a.dtype}"
        )
    if not np.all(np.isfinite(a)):
        raise TaskValueError(f"{_label(task)}: {attr}() holds NaN or inf")
    return a


def check_task(task) -> None:
    """Raises unless ``task`` meets the protocol (module doc); runs no physics.

    ``evaluate`` is traced once by ``jax.eval_shape`` on a batch of
    ``_CHECK_BATCH`` policies, never run; ``demo_theta`` and
    ``exploration_std`` are called.

    Raises:
      TaskTypeError (a TypeError): a missing attribute, a method that is not
        callable, a result of ``evaluate`` without a field, or a field of the
        wrong dtype; ``evaluate`` that cannot be traced.
      TaskValueError (a ValueError): an attribute or field of the wrong shape,
        a range that does not hold the grid, tau0 not on the grid.
    """
    missing = [a for a in REQUIRED if not hasattr(task, a)]
    if missing:
        what = "; ".join(f"{a} ({_WHAT[a]})" for a in missing)
        raise TaskTypeError(
            f"{_label(task)} lacks {what}: see aicsm_jax.tasks.protocol"
        )
    for a in ("name", "units"):
        if not isinstance(getattr(task, a), str):
            raise TaskTypeError(
                f"{_label(task)}: {a} must be a str, got {getattr(task, a)!r}"
            )
    if not task.name:
        raise TaskValueError("a task's name must not be empty")
    for a in ("demo_theta", "exploration_std", "evaluate"):
        if not callable(getattr(task, a)):
            raise TaskTypeError(f"{_label(task)}: {a} must be a method ({_WHAT[a]})")
    P = task.n_params
    if isinstance(P, bool) or not isinstance(P, Integral) or P < 1:
        raise TaskTypeError(f"{_label(task)}: n_params must be an int >= 1, got {P!r}")
    P = int(P)
    grid = np.asarray(task.tau_values)
    if grid.ndim not in (1, 2) or grid.shape[0] < 1 or 0 in grid.shape:
        raise TaskValueError(
            f"{_label(task)}: tau_values must have shape (K,) or (K, k) with K, k "
            f">= 1, got shape {grid.shape}"
        )
    if not np.issubdtype(grid.dtype, np.number) or np.iscomplexobj(grid):
        raise TaskTypeError(
            f"{_label(task)}: tau_values must hold real numbers, got dtype {grid.dtype}"
        )
    grid = grid.astype(np.float64)
    if not np.all(np.isfinite(grid)):
        raise TaskValueError(f"{_label(task)}: tau_values holds NaN or inf")
    k = None if grid.ndim == 1 else grid.shape[1]
    lo, hi, t0 = (_tau_part(task, a, k) for a in ("tau_low", "tau_high", "tau0"))
    tol = 1e-6 * max(1.0, float(np.max(np.abs(grid))))
    if np.any(grid < lo - tol) or np.any(grid > hi + tol):
        raise TaskValueError(
            f"{_label(task)}: tau_values must lie in [tau_low, tau_high] = "
            f"[{lo.tolist()}, {hi.tolist()}], got {grid.tolist()}"
        )
    on_grid = np.isclose(grid, t0) if k is None else np.isclose(grid, t0).all(axis=1)
    if not on_grid.any():
        raise TaskValueError(
            f"{_label(task)}: tau0 = {t0.tolist()} must be one of tau_values "
            f"{grid.tolist()} (the learners start there)"
        )
    _policy_vector(task, "demo_theta", P)
    std = _policy_vector(task, "exploration_std", P)
    if np.any(std < 0):
        raise TaskValueError(f"{_label(task)}: exploration_std() must be >= 0")
    _check_evaluate(task, P, k)


def _check_evaluate(task, P: int, k: int | None) -> None:
    n = _CHECK_BATCH
    thetas = jax.ShapeDtypeStruct((n, P), jnp.float32)
    taus = jax.ShapeDtypeStruct((n,) if k is None else (n, k), jnp.float32)
    call = f"evaluate(thetas {thetas.shape}, taus {taus.shape})"
    try:
        out = jax.eval_shape(task.evaluate, thetas, taus)
    except Exception as e:
        raise TaskTypeError(
            f"{_label(task)}: {call} cannot be traced by JAX (it must be a pure, "
            f"batched JAX function): {type(e).__name__}: {e}"
        ) from e
    lacks = [f for f in RESULT_FIELDS if not hasattr(out, f)]
    if lacks:
        raise TaskTypeError(
            f"{_label(task)}: {call} returned a {type(out).__name__} without "
            f"{lacks}; it must have the fields {list(RESULT_FIELDS)} "
            "(aicsm_jax.tasks.base.RolloutResult)"
        )
    for f in RESULT_FIELDS:
        v = getattr(out, f)
        shape, dtype = getattr(v, "shape", None), getattr(v, "dtype", None)
        if shape != (n,):
            raise TaskValueError(
                f"{_label(task)}: {call}.{f} must have shape ({n},), got {shape}"
            )
        ok = (
            jnp.issubdtype(dtype, jnp.floating)
            if f in _FLOAT_FIELDS
            else jnp.issubdtype(dtype, jnp.bool_)
        )
        if not ok:
            want = "floating" if f in _FLOAT_FIELDS else "bool"
            raise TaskTypeError(
                f"{_label(task)}: {call}.{f} must have a {want} dtype, got {dtype}"
            )


def require(task, names: tuple[str, ...], what: str) -> None:
    """Raises TaskTypeError unless ``task`` has every optional capability in ``names``.

    Args:
      names: attributes ``what`` needs; a name ``"a|b"`` accepts either.
      what: what needs them, e.g. ``"rendering"``.
    """
    lacks = [n for n in names if not any(hasattr(task, a) for a in n.split("|"))]
    if lacks:
        raise TaskTypeError(
            f"{what} needs a task with {', '.join(names)}; {_label(task)} has no "
            f"{', '.join(lacks)} (the built-in MuJoCo tasks have them)"
        )


# ----------------------------------------------------------- naming a task
def is_factory(name: str) -> bool:
    """Whether ``name`` is of the form ``package.module:factory``."""
    return isinstance(name, str) and ":" in name


def check_factory_name(name: str) -> None:
    """Raises TaskValueError unless ``name`` reads ``package.module:factory``."""
    mod, _, attr = name.partition(":")
    parts = mod.split(".")
    if not (
        all(p.isidentifier() for p in parts)
        and all(p.isidentifier() for p in attr.split("."))
    ):
        raise TaskValueError(
            f"a task given as 'package.module:factory' needs a module path and a "
            f"factory name, got {name!r}"
        )


def from_factory(name: str, **kwargs):
    """The checked task ``factory(**kwargs)`` of ``"package.module:factory"``."""
    check_factory_name(name)
    mod_name, _, attr = name.partition(":")
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())  # last: it never shadows an installed package
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as e:
        raise TaskValueError(
            f"task {name!r}: cannot import module {mod_name!r} ({e}); it must be "
            "importable from the current folder or PYTHONPATH"
        ) from e
    except (Exception, SystemExit) as e:  # the user's module failed as it ran
        raise TaskValueError(
            f"task {name!r}: importing module {mod_name!r} failed: {_what(e)}"
        ) from e
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise TaskValueError(f"task {name!r}: module {mod_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise TaskTypeError(f"task {name!r}: {attr!r} is not callable")
    try:
        task = obj(**kwargs)
    except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's code, reported
        raise TaskValueError(
            f"task {name!r}: {attr}(**{kwargs}) failed: {_what(e)}"
        ) from e
    check_task(task)
    return task


def _what(e: BaseException) -> str:
    """A user code's exception in a few words (a SystemExit says it exited)."""
    if isinstance(e, SystemExit):
        return f"it called sys.exit({e.code!r})"
    return f"{type(e).__name__}: {e}"


# The reward forms' ranges: eq. (41) in [0, 1], eq. (44) <= 0.
REWARD_RANGES = {"reward_exp": (0.0, 1.0), "reward_lin": (-np.inf, 0.0)}


def check_outputs(task, result, taus, where: str = "evaluate") -> None:
    """Raises TaskValueError unless ``result`` of ``task.evaluate`` at ``taus``
    (n,) is what the protocol promises: each field (n,), finite floats (bools
    for ``success``/``diverged``) and rewards within ``REWARD_RANGES``; the
    error names the task, the field and its first bad value."""
    taus = np.asarray(taus)
    n = taus.shape[0]
    for f in RESULT_FIELDS:
        v = np.asarray(getattr(result, f))
        if v.shape != (n,):
            raise TaskValueError(
                f"{_label(task)}: {where}.{f} has shape {v.shape}, expected ({n},)"
            )
        if f in _BOOL_FIELDS:
            continue
        lo, hi = REWARD_RANGES.get(f, (-np.inf, np.inf))
        bad = ~np.isfinite(v) | (v < lo) | (v > hi)
        if bad.any():
            i = int(np.argmax(bad))
            rng = f" in [{lo:g}, {hi:g}]" if f in REWARD_RANGES else ""
            raise TaskValueError(
                f"{_label(task)}: {where}.{f} is {float(v[i])} at tau {taus[i]}; it "
                f"must be finite{rng} (aicsm_jax.tasks.protocol)"
            )


def probe(task) -> None:
    """Evaluates the demonstration at every point of the task's grid once and
    checks what comes back (``check_outputs``): a user task that returns NaN or
    rewards out of range fails before a study starts, not after."""
    taus = np.asarray(task.tau_values, np.float32)
    thetas = np.broadcast_to(
        np.asarray(task.demo_theta(), np.float32), (taus.shape[0], task.n_params)
    )
    try:
        res = jax.jit(task.evaluate)(jnp.asarray(thetas), jnp.asarray(taus))
    except Exception as e:  # noqa: BLE001 - the user's code, reported
        raise TaskValueError(
            f"{_label(task)}: evaluate(demo at the grid) failed: {_what(e)}"
        ) from e
    check_outputs(task, res, taus if taus.ndim == 1 else taus[:, 0], "evaluate(demo)")


def spec_record(task) -> dict:
    """What a study's spec records of a task object (its JSON, fingerprinted).

    ``{"name": task.name, "type": "module.Class"}``, plus ``"config"``: the dict
    of ``task.config()`` (or ``task.to_json()``) where the task has one. A
    resumed study whose record differs is refused; a task without ``config()``
    is known by its name and class only, so give it one when its settings
    change its numbers.
    """
    rec = {
        "name": getattr(task, "name", None),
        "type": f"{type(task).__module__}.{type(task).__qualname__}",
    }
    for meth in ("config", "to_json"):
        if callable(getattr(task, meth, None)):
            cfg = getattr(task, meth)()
            if not isinstance(cfg, dict):
                raise TaskTypeError(
                    f"{_label(task)}: {meth}() must return a dict, got "
                    f"{type(cfg).__name__}"
                )
            rec["config"] = cfg
            break
    return rec


def task_label(task) -> str:
    """A short name of what a spec's ``task`` holds (for progress and folders)."""
    if isinstance(task, str):
        return task
    if isinstance(task, dict):
        return str(task.get("name"))
    return str(getattr(task, "name", type(task).__name__))
