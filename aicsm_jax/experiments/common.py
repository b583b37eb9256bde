"""What every experiment of chapter 5 shares: options, tasks, grids, records.

An experiment is declared once, by an ``Experiment`` in its own module: its
thesis section, its options (a frozen dataclass whose presets are instances),
the thesis's numbers it compares with, its rollout plan for ``--dry-run`` and
``run(task, options, out) -> record``.
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable
from numbers import Integral
from pathlib import Path
from typing import Any

import jax
import numpy as np

from aicsm_jax import _validate, plots
from aicsm_jax import io as aio
from aicsm_jax.task_options import TaskOptions
from aicsm_jax.task_options import task_kwargs as task_kwargs  # the experiments'

subplots = plots.subplots  # figures without pyplot: no backend is picked or switched

# Fewer seeds than this leave a statistical claim undecided.
MIN_SEEDS_FOR_TESTS = 5
# PoWER updates on tau0 before the loop, per task (5.4: converged after 6 / 5).
INIT_UPDATES = {"ball_in_cup": 6, "basketball": 5}
BIC_RANGE = (29.0, 43.0)  # ball-in-a-cup's string lengths, cm


COMMON = tuple(f.name for f in dataclasses.fields(TaskOptions))
# The help of the experiments' own options (their flags, through the flag
# table), one text per quantity, whichever experiments have it; not given, a
# flag keeps the --scale preset's value. An experiment adds its own
# (``Experiment.docs``).
OPTION_DOCS = {
    "seeds": "independent runs",
    "updates": "policy updates (PoWER iterations) per run",
    "rollouts": "PoWER rollouts per update",
    "n_best": "PoWER importance sampler: best n rollouts",
    "init_updates": "PoWER updates on tau0 first (None: 6 / 5 per task)",
    "delta": "PoWER updates per selected task (Delta)",
    "gp_steps": "Adam steps per reward-GP fit",
    "gp_restarts": "restarts per reward-GP fit",
    "chunk": "updates per checkpoint (None: a divisor in 5..10)",
    "n_taus": "task parameters spread over the range",
    "blocks": "task blocks of Algorithm 2 before the snapshot",
    "to_optimum": "PoWER updates per task ('to the optimum')",
    "tasks_learned": "tasks learned after the initial one",
    "fit_csm_hyper": "fit the CSM GP's hyper-parameters by evidence",
    "report_seeds": "also report statistics of the first n seeds (thesis: 5)",
}


class ExperimentError(ValueError):
    """Settings or files an experiment cannot run with, in one line; the console
    prints it as ``error: <message>`` and exits, the library never exits."""


def own_fields(o) -> tuple[str, ...]:
    """The options an experiment reads beyond ``TaskOptions``, in their order."""
    return tuple(f.name for f in dataclasses.fields(o) if f.name not in COMMON)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ExperimentOptions(TaskOptions):
    """An experiment's options: the task options, and its own beyond them (a
    subclass's fields, ``own_fields``).

    Every count among its own (an integer field, each entry of a tuple of
    them; None: the experiment's default) must lie in [1, 2**31 - 1]: the one
    check of these numbers, whether they come from flags (the ``--scale``
    preset with the flags given on top) or code.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in own_fields(self):
            v = getattr(self, name)
            for x in v if isinstance(v, tuple | list) else (v,):
                if isinstance(x, Integral) and not isinstance(x, bool):
                    _validate.within(name, x, 1, _validate.INT32_MAX)


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment of chapter 5, declared in one place (its module)."""

    name: str  # the subcommand, e.g. "csm-optima"
    section: str  # the thesis's section, e.g. "5.1.1"
    options: type  # frozen dataclass, a subclass of ExperimentOptions
    presets: dict  # --scale -> options instance
    thesis: dict  # the thesis's numbers it compares with
    plan: Callable  # (task, options) -> [(count, worlds)] of sequential batches
    run: Callable  # (task, options, out, source) -> record (numbers, claims, ...)
    first_task_only: bool = False  # ``all`` runs it on the first --task only
    reanalysable: tuple[str, ...] = ()  # options that only choose what is reported
    vector_tau: bool = False  # also runs on tasks whose tau is a vector (K, k grid)
    docs: dict = dataclasses.field(default_factory=dict)  # help beyond OPTION_DOCS
    # its compute takes the driver's PoWER runs (``power=``, a PowerRunCache)
    shares_power_runs: bool = False


def kwargs_key(kw: dict) -> str:
    """A hashable key of ``make_task`` keyword arguments (physics is a dict)."""
    return json.dumps(kw, sort_keys=True)


def steps_per_rollout(task) -> int:
    """Physics steps of one rollout (0 for the analytic toy task)."""
    n_c, n_s = getattr(task, "n_control", None), getattr(task, "n_substeps", None)
    return int(n_c * n_s) if n_c and n_s else 0


# ---------------------------------------------------------------- the grid
def snap(task, values) -> np.ndarray:
    """Task parameters of the grid nearest to ``values`` (task units)."""
    grid = np.asarray(task.tau_values, float)
    return np.array([grid[np.argmin(np.abs(grid - v))] for v in values], np.float32)


def scaled_taus(task, bic_values) -> np.ndarray:
    """Maps ball-in-a-cup task parameters (29..43 cm) to this task's grid."""
    lo, hi = BIC_RANGE
    f = (np.asarray(bic_values, float) - lo) / (hi - lo)
    return snap(task, task.tau_low + f * (task.tau_high - task.tau_low))


def spread_taus(task, n: int) -> np.ndarray:
    """n grid points spread over the range, tau0 among them (5.2)."""
    taus = list(snap(task, np.linspace(task.tau_low, task.tau_high, n)))
    taus[int(np.argmin(np.abs(np.asarray(taus) - task.tau0)))] = task.tau0
    out = np.unique(np.asarray(taus, np.float32))
    if out.size != n:
        raise ValueError(f"need {n} distinct task parameters of {task.tau_values}")
    return out


def grid_index(task, taus) -> np.ndarray:
    """Index of each of ``taus`` in the task's grid (nearest point)."""
    grid = np.asarray(task.tau_values, float)
    return np.array([int(np.argmin(np.abs(grid - t))) for t in taus])


# ------------------------------------------------------- analysis helpers
def first_reaching(curve: np.ndarray, frac: float = 0.95) -> np.ndarray:
    """First update at which a learning curve has made ``frac`` of its gain.

    "Converged after t updates" (5.4): the first t with
    curve[t] - curve[0] >= frac * (max curve - curve[0]). Works for both reward
    forms (eq. 41 in [0, 1], eq. 44 <= 0); a curve that never improves gives 0.

    Args:
      curve: (..., T+1) rewards after 0..T policy updates.

    Returns:
      (...) int array of policy updates.
    """
    c = np.asarray(curve, float)
    gain = c - c[..., :1]
    top = gain.max(axis=-1, keepdims=True)
    return np.argmax(gain >= frac * top - 1e-12, axis=-1)


def task_order(task_hist: np.ndarray, n_init: int, block: int) -> np.ndarray:
    """Task parameters practised per block (the initial one first).

    Args:
      task_hist: (S, U) task practised in each policy update.
      n_init: updates of the initial block.
      block: updates per later block.

    Returns:
      (S, n_blocks) task parameters, one per block started within the budget.
    """
    t = np.asarray(task_hist)
    starts = [0, *range(n_init, t.shape[1], block)]
    return t[:, starts]


# ----------------------------------------------------------------- records
def jsonable(obj: Any) -> Any:
    """Plain JSON types; NaN and inf become None (standard JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.ndarray, jax.Array)):
        return jsonable(np.asarray(obj).tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return aio.finite_or_none(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    return obj


def record(
    numbers: dict,
    figures: dict,
    told: tuple[list, list, str],
    rollouts: int,
    studies: dict | None = None,
) -> dict:
    """The record ``run`` returns, which result.json carries.

    Args:
      numbers: what the analysis computed.
      figures: figure label -> PNG file name (``save_figure``).
      told: ``(comparisons, claims, summary)``, as each module's ``claims``
        returns them: rows of ``comparison``, rows of ``claim``, one sentence.
      rollouts: the rollouts the experiment's own runs made.
      studies: study name -> its folder, for experiments that ran studies.
    """
    comparisons, claims, summary = told
    rec = {
        "numbers": numbers,
        "comparisons": comparisons,
        "claims": claims,
        "figures": figures,
        "rollouts": rollouts,
        "summary": summary,
    }
    if studies is not None:
        rec["studies"] = studies
    return rec


def staged_run(
    compute: Callable,
    analyse: Callable,
    figures: Callable,
    claims: Callable,
    rollouts: Callable,
    studies: Callable | None = None,
) -> Callable:
    """``run(task, o, out, source=None, **shared) -> record`` of an experiment
    from its stages.

    Each stage takes the task, the options and what the stages before it made,
    in this order:

    - ``compute(task, o, out, source, **shared) -> c``: the runs (studies in
      ``out``; ``source`` is what their specs name for the task,
      ``studies.make_spec``; ``shared``: what the driver hands the experiment,
      e.g. ``power``, its ``PowerRunCache``);
    - ``analyse(task, o, c) -> numbers``;
    - ``figures(task, o, c, numbers, out) -> {label: PNG file name}``;
    - ``claims(task, o, c, numbers) -> (comparisons, claims, summary)``;
    - ``rollouts(c) -> int`` and ``studies(c, out) -> {name: folder}``.
    """

    def run(task, o, out: Path, source: str | None = None, **shared) -> dict:
        c = compute(task, o, out, source, **shared)
        n = analyse(task, o, c)
        rec = record(
            n,
            figures(task, o, c, n, out),
            claims(task, o, c, n),
            rollouts(c),
            None if studies is None else studies(c, out),
        )
        if isinstance(c, dict) and "divergence" in c:  # runs that are no study
            rec["divergence"] = c["divergence"]
        return rec

    return run


def write_json(path: Path, obj: dict) -> None:
    """Writes ``obj`` as JSON (through ``jsonable``), atomically."""
    aio.write_json(path, jsonable(obj))


def save_figure(fig, path: Path) -> str:
    """Writes a figure atomically as PNG; returns its file name."""
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    aio.atomic_write(path, lambda f: f.write(buf.getvalue()))
    return path.name


_num = aio.finite_or_none


def comparison(
    quantity: str,
    thesis: float | None,
    ours: float | None,
    ci: tuple[float | None, float | None] | None = None,
    unit: str = "",
    better: str = "neutral",
) -> dict:
    """One row of the thesis-vs-ours table (results_report.py phrases it)."""
    return {
        "quantity": quantity,
        "thesis": thesis,
        "ours": None if ours is None else _num(ours),
        "ci": None if ci is None else [None if v is None else _num(v) for v in ci],
        "unit": unit,
        "better": better,
    }


def claim(text: str, holds: bool | None, evidence: str) -> dict:
    """A qualitative statement of the thesis and whether our numbers support it."""
    return {"claim": text, "holds": holds, "evidence": evidence}


def fig_name(fig_no: str, suffix: str) -> str:
    """``"Fig. 14"``, ``"skill"`` -> ``"fig14_skill.png"``."""
    return f"{fig_no.replace('. ', '').lower()}_{suffix}.png"
