"""Regenerates every experiment of the thesis's chapter 5, one subcommand each.

    python scripts/thesis_experiments.py csm-optima --task toy --scale small
    python scripts/thesis_experiments.py active-vs-random --task ball_in_cup basketball
    python scripts/thesis_experiments.py all --task ball_in_cup basketball \
        --scale budget --out results
    python scripts/thesis_experiments.py all --task ball_in_cup basketball \
        --scale full --dry-run          # the plan: rollouts, batches, time model

Subcommands (thesis section):
  csm-optima (5.1.1)       PoWER optima for 6 task parameters; CSMs GPDMP-3, RBF-3,
                           RBF-6; Figs. 11-13.
  random-optima (5.1.2)    random task order, each task practised "to the optimum";
                           Fig. 14.
  dasilva (5.1.3)          da Silva et al. 2014 (spatio-temporal reward GP); Fig. 15.
  learning-rate (5.2)      PoWER from the demo on several task parameters; eq. (43)
                           and eq. (34)/(45) fits; Figs. 18-20; are the eq. (44)
                           curves translations of one another?
  reward-model (5.3)       reward GP, eq. (37) predictions and eq. (38) for the
                           next candidate after a few blocks of Algorithm 2, read
                           from an active study's history; Fig. 21.
  active-vs-random (5.4)   Algorithm 2 vs random task order; Figs. 22-23; bootstrap
                           intervals and a Mann-Whitney test.
  ablation                 the thesis's hand-made choices, one at a time.
  all                      all of the above, sizes from --scale.

Every experiment writes ``OUT/<experiment>/<task>/``: PNG figures, then
``result.json`` (config, seeds, versions, device, command, numbers, the thesis's
numbers and the comparisons ``scripts/results_report.py`` turns into
``docs/results.md``). Files are written atomically; ``result.json`` is written
last, so its presence means the experiment finished. Rerunning a finished
experiment with the same config loads it (``--force`` recomputes); the studies
of the learners resume from their checkpoints.

Sharing: ``all`` runs csm-optima's and learning-rate's PoWER runs of the first
task as one batch, and reward-model and ablation (baseline) reuse the active
study of active-vs-random when their settings match (seed i's key does not
depend on the seed count, and the first n updates of a longer study are the
shorter one's).

Batching: every rollout of a PoWER experiment (all task parameters and seeds)
goes to the task in one ``evaluate`` call per update inside one ``lax.scan``;
the task maps its worlds with the batching switch (vmap on a GPU, ``lax.map``
on the CPU). Studies of the learners run through ``aicsm_jax.study.run_study``
(seeds batched by ``batching.batch_map``, sharded over local devices).
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

try:
    import aicsm_jax  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import acquisition, csm, gp, learning_rate, plots, power
from aicsm_jax import study as study_mod
from aicsm_jax._types import Array
from aicsm_jax.experiments.stats import bootstrap_ci, mann_whitney_u, permutation_test
from aicsm_jax.learners import Learner, LearnerConfig, updates_to_success
from aicsm_jax.tasks import TASK_NAMES, make_task

plt = plots.plt  # plots sets the Agg backend before pyplot is imported

# In the order ``all`` runs them: reward-model and ablation reuse the active
# study of active-vs-random.
EXPERIMENTS = (
    "csm-optima",
    "learning-rate",
    "random-optima",
    "dasilva",
    "active-vs-random",
    "reward-model",
    "ablation",
)
SECTIONS = {
    "csm-optima": "5.1.1",
    "random-optima": "5.1.2",
    "dasilva": "5.1.3",
    "learning-rate": "5.2",
    "reward-model": "5.3",
    "active-vs-random": "5.4",
    "ablation": "5.4 / 6",
}
# Experiments the thesis ran on ball-in-a-cup only: ``all`` runs them on the
# first --task (``--every-task`` runs them on every task).
FIRST_TASK_ONLY = ("csm-optima", "reward-model", "random-optima", "dasilva", "ablation")

# The thesis's numbers (chapter 5), per task.
THESIS = {
    "csm_avg_reward": {"gpdmp3": 0.615, "rbf3": 0.405, "rbf6": 0.475},  # 5.1.1
    "power_converged": {"ball_in_cup": 6, "basketball": 5},  # 5.4
    "active_updates": {"ball_in_cup": 20, "basketball": 23},  # 5.4
    "random_success_pct": {"ball_in_cup": 75.0, "basketball": 80.0},  # 5.4
    "random_optima_success_pct": 100.0 / 3.0,  # 5.1.2: 1 of 3 orders succeeded
    "random_optima_fastest": 13,  # 5.1.2: experiment 1, policy updates
}
# Fewer seeds than this leave a statistical claim undecided.
MIN_SEEDS_FOR_TESTS = 5
# Section 5.1.1's task parameters for the string length (29..43 cm).
CSM_TAUS = (30.0, 32.0, 35.0, 37.0, 39.0, 41.0)
CSM_TAUS3 = (30.0, 35.0, 41.0)
BIC_RANGE = (29.0, 43.0)
# PoWER updates on tau0 before the loop, per task (5.4: converged after 6 / 5).
INIT_UPDATES = {"ball_in_cup": 6, "basketball": 5}
# Names of the DMPs whose weights Figs. 12-13 show.
DMP_NAMES = {"ball_in_cup": ("x", "z"), "basketball": ("A2", "A4", "A6")}

ABLATION_VARIANTS = {
    "baseline": {},
    "selection=all": {"csm_selection": "all"},
    "eisp=as_written": {"eisp_variant": "as_written"},
    "eisp=candidate": {"eisp_variant": "candidate"},
    "delta=1": {"delta": 1},
    "delta=4": {"delta": 4},
    "c_d=-0.01": {"c_d": -0.01},
    "c_d=-1": {"c_d": -1.0},
    "lr=eq45": {"lr_model": "exponential_c0"},
}

# Options that only choose what is reported from studies kept in their own
# folders: changing them re-analyses a finished experiment instead of refusing.
REANALYSABLE = {"variants", "report_seeds"}

# Sizes. ``small``: a tiny CPU smoke run (seconds per experiment on the toy
# task). ``full``: the GPU run; see ``--dry-run`` for its rollouts.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "small": {
        "csm-optima": {"seeds": 2, "updates": 4, "rollouts": 4},
        "learning-rate": {"seeds": 2, "updates": 5, "rollouts": 4, "n_taus": 3},
        "reward-model": {
            "seeds": 2,
            "init_updates": 3,
            "delta": 2,
            "blocks": 1,
            "rollouts": 4,
            "gp_steps": 10,
        },
        "random-optima": {
            "seeds": 2,
            "init_updates": 3,
            "to_optimum": 2,
            "tasks_learned": 2,
            "rollouts": 4,
            "gp_steps": 10,
        },
        "dasilva": {
            "seeds": 2,
            "init_updates": 3,
            "to_optimum": 2,
            "tasks_learned": 2,
            "rollouts": 4,
            "gp_steps": 10,
        },
        "active-vs-random": {
            "seeds": 3,
            "updates": 7,
            "init_updates": 3,
            "delta": 2,
            "rollouts": 4,
            "gp_steps": 10,
            "report_seeds": [2],
        },
        "ablation": {
            "seeds": 3,
            "updates": 7,
            "init_updates": 3,
            "delta": 2,
            "rollouts": 4,
            "gp_steps": 10,
            "variants": ["baseline", "delta=1"],
        },
    },
    "full": {
        "csm-optima": {"seeds": 16, "updates": 20, "rollouts": 10},
        "learning-rate": {"seeds": 16, "updates": 20, "rollouts": 10, "n_taus": 5},
        "reward-model": {"seeds": 128, "delta": 2, "blocks": 4, "rollouts": 10},
        "random-optima": {
            "seeds": 32,
            "to_optimum": 6,
            "tasks_learned": 8,
            "rollouts": 10,
        },
        "dasilva": {"seeds": 32, "to_optimum": 6, "tasks_learned": 8, "rollouts": 10},
        "active-vs-random": {
            "seeds": 128,
            "updates": 40,
            "delta": 2,
            "rollouts": 10,
            "report_seeds": [5],
        },
        "ablation": {"seeds": 64, "updates": 40, "delta": 2, "rollouts": 10},
    },
    # The GPU run cut to fit about 8 minutes of rollouts by the --dry-run time
    # model: seeds are nearly free (small batches are latency-bound), policy
    # updates are not, so seeds stay high and updates and variants are cut.
    "budget": {
        "csm-optima": {"seeds": 16, "updates": 10, "rollouts": 10},
        "learning-rate": {"seeds": 16, "updates": 10, "rollouts": 10, "n_taus": 5},
        "reward-model": {"seeds": 128, "delta": 2, "blocks": 4, "rollouts": 10},
        "random-optima": {
            "seeds": 64,
            "to_optimum": 3,
            "tasks_learned": 5,
            "rollouts": 10,
        },
        "dasilva": {"seeds": 64, "to_optimum": 3, "tasks_learned": 5, "rollouts": 10},
        "active-vs-random": {
            "seeds": 128,
            "updates": 30,
            "delta": 2,
            "rollouts": 10,
            "report_seeds": [5],
        },
        "ablation": {
            "seeds": 128,
            "updates": 30,
            "delta": 2,
            "rollouts": 10,
            "variants": ["baseline", "selection=all"],
        },
    },
}
DEFAULTS = {
    "seed": 0,
    "horizon": None,
    "batch_mode": "auto",
    "backend": "mjx",
    "toy_params": 4,
    "n_best": None,
    "init_updates": None,
    "gp_steps": 100,
    "gp_restarts": 2,
    "chunk": None,
    "fit_csm_hyper": False,
    "variants": list(ABLATION_VARIANTS),
    "report_seeds": [5],
    "n_taus": 5,
    "blocks": 4,
    "to_optimum": 6,
    "tasks_learned": 8,
    "delta": 2,
}
# The options each experiment reads (its equivalent command line).
OPTIONS = {
    "csm-optima": ["seeds", "updates", "rollouts", "n_best", "fit_csm_hyper"],
    "learning-rate": ["seeds", "updates", "rollouts", "n_best", "n_taus"],
    "reward-model": [
        "seeds",
        "init_updates",
        "delta",
        "blocks",
        "rollouts",
        "gp_steps",
        "gp_restarts",
    ],
    "random-optima": [
        "seeds",
        "init_updates",
        "to_optimum",
        "tasks_learned",
        "rollouts",
        "gp_steps",
        "gp_restarts",
        "chunk",
    ],
    "dasilva": [
        "seeds",
        "init_updates",
        "to_optimum",
        "tasks_learned",
        "rollouts",
        "gp_steps",
        "gp_restarts",
        "chunk",
    ],
    "active-vs-random": [
        "seeds",
        "updates",
        "init_updates",
        "delta",
        "rollouts",
        "gp_steps",
        "gp_restarts",
        "chunk",
        "report_seeds",
    ],
    "ablation": [
        "seeds",
        "updates",
        "init_updates",
        "delta",
        "rollouts",
        "gp_steps",
        "gp_restarts",
        "chunk",
        "variants",
    ],
}
COMMON = ["seed", "horizon", "batch_mode", "backend", "toy_params"]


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


class TranslationFit(NamedTuple):
    """How well one learning curve, shifted, explains every task parameter's."""

    a_cv: float  # std / mean over tau of the fitted rate a (median over seeds)
    rms_individual: float  # RMS residual of the per-tau fits (reward units)
    rms_common: float  # RMS residual of one curve fitted to the shifted data
    ratio: float  # rms_common / rms_individual (1: the shifts explain it all)
    rel_range: float  # rms_common / the reward range (scale-free)


def translation_analysis(
    t: np.ndarray, J: np.ndarray, params: learning_rate.LRParams, shift_c: bool
) -> TranslationFit:
    """Are the curves J (S, T, n) translations of one another?

    Each curve's fitted model J = c - exp(-a (t - b)) is removed of its shift:
    t -> t - b (and J -> J - c with ``shift_c``, a vertical translation); one
    eq. (45) curve -exp(-a' t') is fitted to all shifted curves of a seed. If the
    curves are translations the common fit is as good as the individual ones
    (ratio near 1) and the rates agree (a_cv near 0).

    Args:
      t: (n,) policy updates.
      J: (S, T, n) eq. (44) rewards per seed, task parameter and update.
      params: fitted LRParams with leaves (S, T).
      shift_c: also remove the fitted asymptote c (eq. 34); False for eq. (45).
    """
    J = np.asarray(J, np.float32)
    S, T, n = J.shape
    a = np.asarray(params.a, float)
    b = np.asarray(params.b, float)
    c = np.asarray(params.c, float)
    model = learning_rate.LRConfig("exponential", fixed_c=None if shift_c else 0.0)
    fitted = np.asarray(
        jax.vmap(jax.vmap(lambda p: learning_rate.evaluate(model, p, jnp.asarray(t))))(
            params
        )
    )
    rms_ind = float(np.sqrt(np.mean((fitted - J) ** 2)))
    ts = (np.asarray(t, float)[None, None, :] - b[..., None]).reshape(S, T * n)
    js = (J - (c[..., None] if shift_c else 0.0)).reshape(S, T * n)
    common_cfg = learning_rate.eq45()
    mask = np.ones((S, T * n), bool)
    common = jax.vmap(lambda tt, jj, mm: learning_rate.fit(common_cfg, tt, jj, mm))(
        jnp.asarray(ts, jnp.float32), jnp.asarray(js, jnp.float32), jnp.asarray(mask)
    )
    pred = np.asarray(
        jax.vmap(lambda p, tt: learning_rate.evaluate(common_cfg, p, tt))(
            common, jnp.asarray(ts, jnp.float32)
        )
    )
    rms_common = float(np.sqrt(np.mean((pred - js) ** 2)))
    span = float(np.ptp(J)) or 1.0
    cv = np.std(a, axis=1) / np.maximum(np.abs(np.mean(a, axis=1)), 1e-12)
    return TranslationFit(
        a_cv=float(np.median(cv)),
        rms_individual=rms_ind,
        rms_common=rms_common,
        ratio=rms_common / max(rms_ind, 1e-12),
        rel_range=rms_common / span,
    )


# ---------------------------------------------------------- files and metadata
def _atomic_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for reading
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
        v = float(obj)
        return v if math.isfinite(v) else None
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    return obj


def write_json(path: Path, obj: dict) -> None:
    _atomic_bytes(path, json.dumps(jsonable(obj), indent=2).encode())


def save_figure(fig, path: Path) -> str:
    """Writes a figure atomically as PNG; returns its file name."""
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    _atomic_bytes(path, buf.getvalue())
    return path.name


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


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


# ------------------------------------------------------------------- the tasks
_TASKS: dict[tuple, Any] = {}


def task_kwargs(name: str, o: dict) -> dict:
    """Keyword arguments of ``make_task`` (the toy task has no horizon)."""
    if name == "toy":
        # The toy task on the ball-in-a-cup grid 29..43 cm with tau0 = 35 cm.
        return {"n_params": int(o["toy_params"]), "tau0": 35.0}
    kw = {} if o.get("horizon") is None else {"horizon": float(o["horizon"])}
    if o.get("backend", "mjx") != "mjx":
        kw["backend"] = o["backend"]
    return kw


def get_task(name: str, o: dict):
    kw = task_kwargs(name, o)
    key = (name, tuple(sorted(kw.items())))
    if key not in _TASKS:
        _TASKS[key] = make_task(name, **kw)
    return _TASKS[key]


def steps_per_rollout(task) -> int:
    """Physics steps of one rollout (0 for the analytic toy task)."""
    n_c, n_s = getattr(task, "n_control", None), getattr(task, "n_substeps", None)
    return int(n_c * n_s) if n_c and n_s else 0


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
    grid = np.asarray(task.tau_values, float)
    return np.array([int(np.argmin(np.abs(grid - t))) for t in taus])


# ----------------------------------------------------------- PoWER, batched
class PowerCurves(NamedTuple):
    """Mean policy before the first (index 0) and after each PoWER update."""

    theta: Array  # (U+1, B, P) policy parameters
    reward_exp: Array  # (U+1, B) eq. (41)
    reward_lin: Array  # (U+1, B) eq. (44)
    success: Array  # (U+1, B) bool
    distance: Array  # (U+1, B) m


def make_power_curves(task, n_updates: int, n_rollouts: int, n_best: int):
    """Returns jitted ``run(keys (B, 2), taus (B,)) -> PowerCurves``.

    Item b runs PoWER (Algorithm 1) on taus[b] from the demonstration. Per
    update all B * n_rollouts exploratory rollouts go to the task in one
    ``evaluate`` call, then the B mean policies in another (their rewards are
    the learning curves of 5.2).
    """
    cfg = power.PowerConfig(
        n_params=task.n_params,
        n_rollouts=n_rollouts,
        n_best=n_best,
        memory=max(n_best, n_rollouts * n_updates),
    )
    theta0 = jnp.asarray(task.demo_theta(), jnp.float32)
    sigma0 = jnp.asarray(task.exploration_std(), jnp.float32)
    P, N = task.n_params, n_rollouts

    def run(keys: Array, taus: Array) -> PowerCurves:
        B = taus.shape[0]
        st0 = power.init(cfg, theta0, sigma0)
        st = jax.tree.map(lambda x: jnp.broadcast_to(x, (B, *x.shape)), st0)
        ev0 = task.evaluate(jnp.broadcast_to(theta0, (B, P)), taus)

        def step(st, u):
            ks = jax.vmap(lambda k: jax.random.fold_in(k, u))(keys)
            thetas = jax.vmap(lambda k, s: power.sample(k, cfg, s))(ks, st)
            res = task.evaluate(thetas.reshape(B * N, P), jnp.repeat(taus, N))
            st = jax.vmap(lambda s, th, r: power.update(cfg, s, th, r))(
                st, thetas, res.reward_exp.reshape(B, N)
            )
            ev = task.evaluate(st.theta, taus)
            return st, (st.theta, ev)

        _, (ths, evs) = jax.lax.scan(step, st, jnp.arange(n_updates))

        def cat(first, rest):
            return jnp.concatenate([first[None], rest])

        return PowerCurves(
            theta=cat(jnp.broadcast_to(theta0, (B, P)), ths),
            reward_exp=cat(ev0.reward_exp, evs.reward_exp),
            reward_lin=cat(ev0.reward_lin, evs.reward_lin),
            success=cat(ev0.success, evs.success),
            distance=cat(ev0.distance, evs.distance),
        )

    return jax.jit(run)


_POWER_CACHE: dict[tuple, tuple[list[float], PowerCurves]] = {}


def _power_key(task, o: dict) -> tuple:
    kw = tuple(sorted(task_kwargs(task.name, o).items()))
    return (
        task.name,
        kw,
        int(o["seeds"]),
        int(o["seed"]),
        int(o["updates"]),
        int(o["rollouts"]),
        int(o["n_best"]),
    )


def power_runs(task, taus: np.ndarray, o: dict) -> tuple[PowerCurves, int]:
    """PoWER on every (seed, tau): curves with leaves (U+1, S, T, ...).

    The key of (seed s, tau) is fold_in(seed key s, grid index of tau), so a
    curve does not depend on which other seeds or taus run beside it; runs are
    kept in memory and a later call for a subset of their taus (same sizes)
    takes them from there (``all`` runs csm-optima's and learning-rate's taus
    of one task as one batch).

    Returns:
      (curves, the rollouts they rest on).
    """
    S, T = int(o["seeds"]), len(taus)
    U, N = int(o["updates"]), int(o["rollouts"])
    n_best = int(o["n_best"])
    if not 1 <= n_best <= U * N:
        raise ValueError(f"n_best must lie in [1, updates * rollouts], got {n_best}")
    rollouts = S * T * (1 + U * (N + 1))
    key = _power_key(task, o)
    hit = _POWER_CACHE.get(key)
    want = [float(t) for t in taus]
    if hit is not None and set(want) <= set(hit[0]):
        idx = np.array([hit[0].index(t) for t in want])
        return jax.tree.map(lambda x: x[:, :, idx], hit[1]), rollouts
    keys = study_mod.seed_keys(int(o["seed"]), S)
    gidx = jnp.asarray(grid_index(task, taus))
    item_keys = jax.vmap(lambda k: jax.vmap(lambda i: jax.random.fold_in(k, i))(gidx))(
        keys
    ).reshape(S * T, -1)
    item_taus = jnp.tile(jnp.asarray(taus, jnp.float32), S)
    run = make_power_curves(task, U, N, n_best)
    cur = jax.block_until_ready(run(item_keys, item_taus))
    cur = jax.tree.map(
        lambda x: np.asarray(x).reshape(x.shape[0], S, T, *x.shape[2:]), cur
    )
    _POWER_CACHE[key] = (want, cur)
    return cur, rollouts


def power_taus(exp: str, task, o: dict) -> np.ndarray:
    """The task parameters a PoWER experiment runs."""
    if exp == "csm-optima":
        return scaled_taus(task, CSM_TAUS)
    return spread_taus(task, int(o["n_taus"]))


# ----------------------------------------------------------- study helpers
def learner_config(o: dict, task_name: str, **kw) -> LearnerConfig:
    init = o.get("init_updates") or INIT_UPDATES.get(task_name, 6)
    base = {
        "n_init_updates": int(init),
        "n_rollouts": int(o["rollouts"]),
        "n_best": min(int(o["rollouts"]), 10),
        "gp_steps": int(o["gp_steps"]),
        "gp_restarts": int(o["gp_restarts"]),
    }
    base.update(kw)
    cfg = LearnerConfig(**base)
    cfg.validate()
    return cfg


def _spec_key(spec_json: dict, drop_updates: bool = False) -> dict:
    d = json.loads(json.dumps(spec_json, default=str))
    d.pop("n_seeds", None)
    d.pop("chunk", None)
    if drop_updates:
        d["learner"] = dict(d["learner"])
        d["learner"].pop("n_updates", None)
    return d


def run_or_load(
    spec: study_mod.StudySpec,
    out_dir: Path,
    reuse: list[Path] = (),
    allow_longer: bool = False,
) -> dict:
    """Runs a study, resumes it, or loads it (or the first seeds of a reusable one).

    A folder in ``reuse`` whose finished study has the same spec (apart from the
    seed count and chunk) and at least as many seeds gives the answer without
    running: seed i's key does not depend on the seed count. With
    ``allow_longer`` a study with a larger budget of updates is reused too (its
    first ``n_updates`` updates are the shorter run's: the budget only sizes
    the masked database).
    """
    want = _spec_key(spec.to_json(), allow_longer)
    n_upd = spec.learner.n_updates
    for r in reuse:
        try:
            meta = study_mod.load_config(r)
        except study_mod.ResultsError:
            continue
        have = meta["spec"]["learner"]["n_updates"]
        if (
            meta.get("complete")
            and _spec_key(meta["spec"], allow_longer) == want
            and meta["spec"]["n_seeds"] >= spec.n_seeds
            and (have == n_upd or (allow_longer and have >= n_upd))
        ):
            res = study_mod.load_results(r)
            print(f"reusing seeds 0..{spec.n_seeds - 1}, updates 1..{n_upd} of {r}")
            out = {k: res[k][: spec.n_seeds, :n_upd] for k in _HIST_KEYS}
            out["meta"], out["tau_values"] = res["meta"], res["tau_values"]
            out["reused_from"] = str(r)
            return out
    if (out_dir / "config.json").exists():
        meta = study_mod.load_config(out_dir)
        same = meta["spec"] == json.loads(json.dumps(spec.to_json(), default=str))
        if not same:
            raise SystemExit(
                f"error: {out_dir} holds a study with other settings; remove it, pass "
                "--force, or choose another --out"
            )
        if not meta.get("complete"):
            study_mod.run_study(spec, out_dir, resume=True)
    else:
        study_mod.run_study(spec, out_dir)
    return study_mod.load_results(out_dir)


_HIST_KEYS = (
    "sp_exp",
    "sp_lin",
    "success_rate",
    "reward_exp",
    "reward_lin",
    "task",
    "eisp",
    "lr_params",
    "rollouts",
)


def default_chunk(n_updates: int) -> int:
    """Updates per checkpoint: a divisor of the budget in 5..10 (one compiled
    chunk, resumable after a time limit), else the whole budget."""
    if n_updates <= 10:
        return n_updates
    for d in range(10, 4, -1):
        if n_updates % d == 0:
            return d
    return n_updates


def make_spec(task_name: str, cfg: LearnerConfig, o: dict, n_seeds=None):
    return study_mod.StudySpec(
        task=task_name,
        learner=cfg,
        n_seeds=int(n_seeds or o["seeds"]),
        seed=int(o["seed"]),
        chunk=int(o.get("chunk") or default_chunk(cfg.n_updates)),
        task_kwargs=task_kwargs(task_name, o),
        batch_mode=o["batch_mode"],
    )


def success_stats(first: np.ndarray, n_updates: int) -> dict:
    """Updates-to-success summary over seeds (inf = never within the budget)."""
    ok = np.isfinite(first)
    cens = np.where(ok, first, n_updates + 1.0)
    med = float(np.median(cens))
    lo, hi = bootstrap_ci(cens, np.median)
    q1, q3 = np.quantile(cens, [0.25, 0.75])

    def cap(v):
        return None if v > n_updates else float(v)

    return {
        "n_seeds": int(first.size),
        "succeeded_pct": 100.0 * float(ok.mean()),
        "median": cap(med),
        "median_ci": [cap(lo), cap(hi)],
        "iqr": [cap(q1), cap(q3)],
        "mean_of_successful": float(first[ok].mean()) if ok.any() else None,
        "min": float(first.min()) if ok.any() else None,
        "censored_at": n_updates + 1,
    }


def _seed_band(ax, y: np.ndarray, color: str, label: str, n_lines: int = 0):
    """Mean +- 1 std over seeds (plots.mean_band), with a few seeds drawn thin."""
    x = np.arange(1, y.shape[1] + 1)
    for i in range(min(n_lines, y.shape[0])):
        ax.plot(x, y[i], lw=0.8, alpha=0.7, color=f"C{i}")
    plots.mean_band(ax, y, label, color)


# ----------------------------------------------------------------- experiments
def exp_csm_optima(task_name: str, o: dict, out: Path) -> dict:
    """5.1.1: CSMs from PoWER optima; average reward (eq. 41) over tau_eval."""
    task = get_task(task_name, o)
    taus6 = power_taus("csm-optima", task, o)
    taus3 = scaled_taus(task, CSM_TAUS3)
    if len(set(taus6.tolist())) != 6:
        raise ValueError(f"the task grid is too coarse for 6 optima: {taus6}")
    cur, rollouts = power_runs(task, taus6, o)
    S, P = int(o["seeds"]), task.n_params
    # The optimum of (seed, tau): the best mean policy PoWER visited (eq. 41).
    best_t = np.argmax(cur.reward_exp, axis=0)  # (S, 6)
    opt = np.take_along_axis(cur.theta, best_t[None, ..., None], axis=0)[0]  # (S,6,P)
    opt_reward = np.take_along_axis(cur.reward_exp, best_t[None], axis=0)[0]
    in3 = np.isin(taus6, taus3)

    grid = jnp.asarray(task.tau_values, jnp.float32)
    fine = jnp.linspace(task.tau_low, task.tau_high, 141, dtype=jnp.float32)
    names = ("gpdmp3", "rbf3", "rbf6")
    kernels = ("gpdmp", "rbf", "rbf")
    masks = (in3, in3, np.ones(6, bool))
    cfgs = [
        csm.CSMConfig(
            tau_low=task.tau_low,
            tau_high=task.tau_high,
            kernel=k,
            selection="all",
            capacity=6,
            fit_hyper=bool(o["fit_csm_hyper"]),
        )
        for k in kernels
    ]

    def predict_all(key, thetas):  # thetas (6, P) -> ((3, K, P), (3, G, P))
        out_k, out_f = [], []
        for cfg, m in zip(cfgs, masks):
            valid = jnp.asarray(m)
            db = csm.Database(
                taus=jnp.asarray(taus6)[:, None],
                thetas=thetas,
                valid=valid,
                stamp=jnp.where(valid, jnp.arange(6), -1).astype(jnp.int32),
                count=jnp.sum(valid).astype(jnp.int32),
            )
            model = csm.fit(key, cfg, db)
            pred = jax.vmap(lambda t, c=cfg, mo=model: csm.predict(c, mo, t[None]))
            out_k.append(pred(grid))
            out_f.append(pred(fine))
        return jnp.stack(out_k), jnp.stack(out_f)

    @jax.jit
    def evaluate_csms(keys, opt):
        th_k, th_f = jax.vmap(predict_all)(keys, opt)  # (S, 3, K, P), (S, 3, G, P)
        K = grid.shape[0]
        res = task.evaluate(th_k.reshape(-1, P), jnp.tile(grid, S * 3))
        return res._replace(
            **{f: getattr(res, f).reshape(S, 3, K) for f in res._fields}
        ), th_f

    keys = study_mod.seed_keys(int(o["seed"]) + 1, S)
    res, th_f = evaluate_csms(keys, jnp.asarray(opt))
    rollouts += S * 3 * len(task.tau_values)
    r_exp = np.asarray(res.reward_exp)  # (S, 3, K)
    avg = r_exp.mean(axis=2)  # (S, 3) eq. (41) averaged over tau_eval
    succ = np.asarray(res.success).mean(axis=2)
    th_f = np.asarray(th_f)

    # Figs. 12-13: per DMP the weight whose optima vary most over tau (seed 0).
    n_dmp = len(DMP_NAMES.get(task_name, ("1", "2")))
    per = P // n_dmp
    dmp_names = DMP_NAMES.get(task_name, ("1", "2"))
    weights = [
        int(d * per + np.argmax(np.std(opt[0, :, d * per : (d + 1) * per], axis=0)))
        for d in range(min(2, n_dmp))
    ]

    figs = {}
    colors = {"gpdmp3": "tab:blue", "rbf3": "tab:orange", "rbf6": "tab:green"}
    labels = {
        "gpdmp3": "GPDMP, 3 samples",
        "rbf3": "RBF, 3 samples",
        "rbf6": "RBF, 6 samples",
    }
    fig, ax = plt.subplots(figsize=(7, 4.2))
    taus_np = np.asarray(task.tau_values)
    for i, nm in enumerate(names):
        m, s = r_exp[:, i].mean(0), r_exp[:, i].std(0)
        ax.plot(
            taus_np,
            m,
            "o-",
            color=colors[nm],
            label=f"{labels[nm]} (mean {avg[:, i].mean():.3f})",
        )
        ax.fill_between(taus_np, m - s, m + s, color=colors[nm], alpha=0.15, lw=0)
    for t in taus6:
        ax.axvline(t, color="0.8", lw=0.8, zorder=0)
    ax.set_xlabel(f"task parameter tau ({task.units})")
    ax.set_ylabel("reward, eq. (41)")
    ax.set_title(
        f"Fig. 11: skill performance of CSMs ({task_name}, {S} seeds, +-1 std)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["Fig. 11"] = save_figure(fig, out / "fig11_csm_reward.png")
    fine_np = np.asarray(fine)
    for fig_no, w, dn in zip(("Fig. 12", "Fig. 13"), weights, dmp_names):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for i, nm in enumerate(names):
            ax.plot(fine_np, th_f[0, i, :, w], color=colors[nm], label=labels[nm])
        ax.plot(taus6, opt[0, :, w], "ks", mfc="none", label="optima (6)")
        ax.plot(
            taus6[in3],
            opt[0, in3, w],
            "k*",
            ms=10,
            label="optima used by the 3-sample CSMs",
        )
        ax.set_xlabel(f"task parameter tau ({task.units})")
        ax.set_ylabel(f"DMP {dn} weight {w % per}")
        ax.set_title(f"{fig_no}: CSM of DMP {dn}, weight {w % per} (seed 0)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        figs[fig_no] = save_figure(
            fig, out / f"{fig_no.replace('. ', '').lower()}_csm_weight.png"
        )

    mean_avg = {nm: float(avg[:, i].mean()) for i, nm in enumerate(names)}
    ci = {nm: bootstrap_ci(avg[:, i], np.mean) for i, nm in enumerate(names)}
    is_bic = task_name == "ball_in_cup"
    comps = [
        comparison(
            f"average reward eq. (41) over tau_eval, {labels[nm]}",
            THESIS["csm_avg_reward"][nm] if is_bic else None,
            mean_avg[nm],
            ci[nm],
            better="higher",
        )
        for nm in names
    ]
    order_ok = bool(mean_avg["gpdmp3"] > mean_avg["rbf6"] > mean_avg["rbf3"])
    if np.ptp(list(mean_avg.values())) < 1e-6:
        order_ok = None  # all equal (e.g. no reward anywhere): undecided
    wins = float(np.mean((avg[:, 0] > avg[:, 2]) & (avg[:, 2] > avg[:, 1])))
    claims = [
        claim(
            "GPDMP from 3 optima beats RBF from 6, which beats RBF from 3 (Fig. 11)",
            order_ok,
            f"means {mean_avg['gpdmp3']:.3f} / {mean_avg['rbf6']:.3f} / "
            f"{mean_avg['rbf3']:.3f}; the order holds in {100 * wins:.0f} % of seeds",
        )
    ]
    numbers = {
        "taus": taus6,
        "taus3": taus3,
        "avg_reward": mean_avg,
        "avg_reward_ci": ci,
        "avg_reward_per_seed": {nm: avg[:, i] for i, nm in enumerate(names)},
        "success_pct": {
            nm: 100 * float(succ[:, i].mean()) for i, nm in enumerate(names)
        },
        "reward_per_tau_mean": {nm: r_exp[:, i].mean(0) for i, nm in enumerate(names)},
        "optimum_reward_mean": opt_reward.mean(0),
        "optimum_success_pct": 100
        * float(np.take_along_axis(cur.success, best_t[None], axis=0)[0].mean()),
        "weights_plotted": weights,
    }
    summary = (
        f"CSM average reward (eq. 41): GPDMP-3 {mean_avg['gpdmp3']:.3f}, "
        f"RBF-3 {mean_avg['rbf3']:.3f}, RBF-6 {mean_avg['rbf6']:.3f} "
        "(thesis 0.615 / 0.405 / 0.475)"
    )
    return {
        "numbers": numbers,
        "comparisons": comps,
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
    }


def exp_learning_rate(task_name: str, o: dict, out: Path) -> dict:
    """5.2: learning curves of PoWER from the demo; eqs. (43), (34), (45) fits."""
    task = get_task(task_name, o)
    taus = power_taus("learning-rate", task, o)
    cur, rollouts = power_runs(task, taus, o)
    U = int(o["updates"])
    t = np.arange(U + 1, dtype=np.float32)
    J41 = np.moveaxis(cur.reward_exp, 0, -1)  # (S, T, U+1)
    J44 = np.moveaxis(cur.reward_lin, 0, -1)
    _S, T = J41.shape[:2]
    i0 = int(np.argmin(np.abs(taus - task.tau0)))
    # eq. (43): d = the highest reward PoWER reached on tau0 (median over seeds).
    d_star = float(np.median(J41[:, i0].max(axis=-1)))
    cfg43 = learning_rate.LRConfig("logistic", fixed_c=1.0, fixed_d=max(d_star, 1e-6))
    cfg34, cfg45 = learning_rate.eq34(), learning_rate.eq45()
    mask = jnp.ones(U + 1, bool)

    def fit_all(cfg, J):
        f = jax.jit(
            jax.vmap(
                jax.vmap(lambda j: learning_rate.fit(cfg, jnp.asarray(t), j, mask))
            )
        )
        p = f(jnp.asarray(J, jnp.float32))
        pred = jax.vmap(
            jax.vmap(lambda q: learning_rate.evaluate(cfg, q, jnp.asarray(t)))
        )(p)
        return p, np.asarray(pred)

    p43, f43 = fit_all(cfg43, J41)
    p34, f34 = fit_all(cfg34, J44)
    p45, f45 = fit_all(cfg45, J44)

    def r2(J, pred):
        ss_res = ((J - pred) ** 2).sum(-1)
        ss_tot = ((J - J.mean(-1, keepdims=True)) ** 2).sum(-1)
        return float(np.median(1.0 - ss_res / np.maximum(ss_tot, 1e-12)))

    tr34 = translation_analysis(t, J44, p34, shift_c=True)
    tr45 = translation_analysis(t, J44, p45, shift_c=False)
    conv = first_reaching(J41[:, i0])  # (S,) PoWER on tau0 "converged"
    succ0 = np.moveaxis(cur.success, 0, -1)[:, i0]  # (S, U+1)
    first_succ = np.where(succ0.any(-1), succ0.argmax(-1), np.inf)
    init41 = J41[:, :, 0]
    init44 = J44[:, :, 0]

    def rel_spread(init, J):
        return float(
            np.median(init.std(axis=1) / np.maximum(np.ptp(J, axis=(1, 2)), 1e-12))
        )

    translations = bool(tr45.a_cv <= 0.25 and tr45.ratio <= 2.0)
    figs = {}
    colors = plt.cm.viridis(np.linspace(0, 0.9, T))
    tf = np.linspace(0, U, 200, dtype=np.float32)
    # Fig. 18: eq. (43) on eq. (41) rewards (seed 0).
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for k in range(T):
        q = jax.tree.map(lambda x, k=k: x[0, k], p43)
        ax.plot(t, J41[0, k], "o", color=colors[k], ms=4)
        ax.plot(
            tf,
            learning_rate.evaluate(cfg43, q, tf),
            color=colors[k],
            label=f"tau = {taus[k]:g} {task.units}",
        )
    ax.set_xlabel("policy updates")
    ax.set_ylabel("reward, eq. (41)")
    ax.set_title(
        f"Fig. 18: logistic model eq. (43), d = {d_star:.2f} ({task_name}, seed 0)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["Fig. 18"] = save_figure(fig, out / "fig18_logistic.png")
    # Figs. 19-20: eq. (34) on eq. (44) rewards, and the curves shifted by b (and c).
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k in range(T):
        q = jax.tree.map(lambda x, k=k: x[0, k], p34)
        ax1.plot(t, J44[0, k], "o", color=colors[k], ms=4)
        ax1.plot(
            tf,
            learning_rate.evaluate(cfg34, q, tf),
            color=colors[k],
            label=f"tau = {taus[k]:g} {task.units}",
        )
        ax2.plot(
            t - float(q.b), J44[0, k] - float(q.c), "o-", color=colors[k], ms=3, lw=0.8
        )
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("reward, eq. (44)")
    ax1.set_title("eq. (34) fits per task parameter")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_xlabel("policy updates - b (fitted shift)")
    ax2.set_ylabel("reward - c (fitted asymptote)")
    ax2.set_title(
        f"shifted: CV(a) {tr34.a_cv:.2f}, common/individual RMS {tr34.ratio:.2f}"
    )
    ax2.grid(alpha=0.3)
    fig_no = "Fig. 20" if task_name == "basketball" else "Fig. 19"
    fig.suptitle(f"{fig_no}: learning-rate model for {task_name} (seed 0)")
    figs[fig_no] = save_figure(
        fig, out / f"{fig_no.replace('. ', '').lower()}_exponential.png"
    )

    th_conv = THESIS["power_converged"].get(task_name)
    conv_ci = bootstrap_ci(conv.astype(float), np.median)
    comps = [
        comparison(
            "PoWER on tau0: updates until 95 % of its eq. (41) reward gain",
            th_conv,
            float(np.median(conv)),
            conv_ci,
            "updates",
            "lower",
        ),
    ]
    fs_ok = np.isfinite(first_succ)
    claims = [
        claim(
            "eq. (44) learning curves of different task parameters are translations "
            "of one another (5.2.2)",
            translations,
            f"eq. (45) fits: rate a varies by CV {tr45.a_cv:.2f} over tau; one curve "
            f"fitted to all curves shifted by their b has {tr45.ratio:.2f}x the RMS "
            f"residual of the individual fits ({100 * tr45.rel_range:.1f} % of the "
            f"reward range); with eq. (34) (shift in t and J): CV {tr34.a_cv:.2f}, "
            f"ratio {tr34.ratio:.2f}",
        ),
        claim(
            "with the same initial policy the eq. (41) rewards hardly separate the "
            "task parameters, the eq. (44) rewards do (5.2.1-5.2.2)",
            bool(rel_spread(init44, J44) > rel_spread(init41, J41)),
            f"spread of the initial reward over tau relative to its range: eq. (41) "
            f"{rel_spread(init41, J41):.3f}, eq. (44) {rel_spread(init44, J44):.3f}",
        ),
    ]
    numbers = {
        "taus": taus,
        "tau0": task.tau0,
        "d_eq43": d_star,
        "fit_eq43": {k: np.asarray(v) for k, v in p43._asdict().items()},
        "fit_eq34": {k: np.asarray(v) for k, v in p34._asdict().items()},
        "fit_eq45": {k: np.asarray(v) for k, v in p45._asdict().items()},
        "r2_median": {"eq43": r2(J41, f43), "eq34": r2(J44, f34), "eq45": r2(J44, f45)},
        "translation_eq34": tr34._asdict(),
        "translation_eq45": tr45._asdict(),
        "curves_are_translations": translations,
        "power_tau0_converged_median": float(np.median(conv)),
        "power_tau0_converged_per_seed": conv,
        "power_tau0_first_success_median": float(np.median(first_succ))
        if fs_ok.all()
        else None,
        "power_tau0_success_pct": 100.0 * float(fs_ok.mean()),
        "reward_exp_mean": J41.mean(0),
        "reward_lin_mean": J44.mean(0),
    }
    summary = (
        f"PoWER on tau0 made 95 % of its gain after {np.median(conv):g} updates "
        f"(thesis {th_conv}); eq. (45) rate CV over tau {tr45.a_cv:.2f}, "
        f"shifted-common/individual RMS {tr45.ratio:.2f} -> translations: {translations}"
    )
    return {
        "numbers": numbers,
        "comparisons": comps,
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
    }


def exp_reward_model(task_name: str, o: dict, out: Path) -> dict:
    """5.3: reward GP, eq. (37) per tau and eq. (38) for the next candidate.

    Everything comes from the history of an active study: the CSM's rewards on
    tau_eval after ``n_before`` updates (a block boundary), the learning-rate
    model in force, the task the learner practised next and the rewards after
    that block. The active study of ``active-vs-random`` is reused when its
    settings match (no rollouts), else a short one is run.
    """
    task = get_task(task_name, o)
    delta = int(o["delta"])
    cfg = learner_config(o, task_name, learner="active", delta=delta)
    n_before = cfg.n_init_updates + delta * int(o["blocks"])
    cfg = cfg.replace(n_updates=n_before + delta)
    if cfg.lr_model != "exponential":
        raise ValueError("reward-model reads eq. (34) parameters from the history")
    lrn = Learner(task, cfg)  # its GP, learning-rate and EISP settings
    S = int(o["seeds"])
    reuse = [out.parent.parent / "active-vs-random" / task_name / "active"]
    hist = run_or_load(make_spec(task_name, cfg, o), out / "study", reuse, True)
    u = n_before  # first update of the next block (0-based)
    r_now = np.asarray(hist["reward_lin"])[:, u - 1]  # (S, K)
    lrp = np.asarray(hist["lr_params"])[:, u - 1]  # (S, 3): a, b, c in force
    lr_now = learning_rate.LRParams(
        a=jnp.asarray(lrp[:, 0]),
        b=jnp.asarray(lrp[:, 1]),
        c=jnp.asarray(lrp[:, 2]),
        d=jnp.zeros(S),
    )
    practised = np.asarray(hist["task"])[:, u]  # (S,) the learner's own choice
    learner_eisp = np.asarray(hist["eisp"])[:, u]
    after = np.asarray(hist["reward_lin"])[:, u + delta - 1]  # (S, K) after the block
    lo, hi = task.tau_low, task.tau_high
    taus = lrn.tau_eval
    fine = jnp.linspace(lo, hi, 141, dtype=jnp.float32)

    def scale(x):
        return (2.0 * (x - lo) / (hi - lo) - 1.0)[:, None]

    def analyse(key, r, lr):
        y = r[:, None]
        mask = jnp.ones(taus.shape[0], bool)
        params = gp.fit(key, lrn.reward_gp, scale(taus), y, mask)  # line 8
        post = gp.posterior(lrn.reward_gp, params, scale(taus), y, mask)
        mu, var = gp.predict_batch(lrn.reward_gp, post, scale(taus))
        mu_f, var_f = gp.predict_batch(lrn.reward_gp, post, scale(fine))
        dr = acquisition.predicted_improvement(lrn.eisp_cfg, lrn.lr_cfg, lr, mu[:, 0])
        dr_f = acquisition.predicted_improvement(
            lrn.eisp_cfg, lrn.lr_cfg, lr, mu_f[:, 0]
        )
        eisp = acquisition.eisp_learning_rate(
            lrn.eisp_cfg, lrn.lr_cfg, lr, taus[:, None], mu[:, 0], lo, hi
        )
        return {
            "y": y[:, 0],
            "mu": mu[:, 0],
            "sd": jnp.sqrt(var),
            "mu_f": mu_f[:, 0],
            "sd_f": jnp.sqrt(var_f),
            "dr": dr,
            "dr_f": dr_f,
            "eisp": eisp,
        }

    an = jax.jit(jax.vmap(analyse))(
        study_mod.seed_keys(int(o["seed"]) + 7, S), jnp.asarray(r_now), lr_now
    )
    an = {k: np.asarray(v) for k, v in an.items()}
    taus_np = np.asarray(taus)
    c_d = cfg.c_d

    def eq38(mu, dr, tau_c, grid):
        w = np.exp(c_d * (grid - tau_c) ** 2)
        c = int(np.argmin(np.abs(taus_np - tau_c)))
        gain = dr if cfg.eisp_variant == "as_written" else dr[c]
        return mu + gain * w

    pred = np.stack(
        [eq38(an["mu"][s], an["dr"][s], practised[s], taus_np) for s in range(S)]
    )
    k_pr = grid_index(task, practised)
    rmse_pred = float(np.sqrt(np.mean((pred - after) ** 2)))
    rmse_same = float(np.sqrt(np.mean((an["y"] - after) ** 2)))
    gain_pred = an["dr"][np.arange(S), k_pr]
    gain_obs = after[np.arange(S), k_pr] - an["y"][np.arange(S), k_pr]
    chosen = np.argmax(an["eisp"], axis=1)  # our refit of line 8 (another key)
    agree = float(np.mean(taus_np[chosen] == practised))

    # Fig. 21 (seed 0), with the learner's own choice and EISP values.
    s = 0
    fine_np = np.asarray(fine)
    c0 = int(k_pr[s])
    tau_c = taus_np[c0]
    w_f = np.exp(c_d * (fine_np - tau_c) ** 2)
    gain_f = an["dr_f"][s] if cfg.eisp_variant == "as_written" else an["dr"][s, c0]
    fig, (ax, axe) = plt.subplots(
        2, 1, figsize=(7, 6), sharex=True, height_ratios=[3, 1]
    )
    ax.plot(taus_np, an["y"][s], "b*", ms=9, label="observed rewards of the CSM")
    ax.plot(fine_np, an["mu_f"][s], "b-", label="reward model R(tau) (GP)")
    ax.fill_between(
        fine_np,
        an["mu_f"][s] - 2 * an["sd_f"][s],
        an["mu_f"][s] + 2 * an["sd_f"][s],
        color="b",
        alpha=0.1,
        lw=0,
    )
    ax.plot(
        taus_np,
        an["mu"][s] + an["dr"][s],
        "r*",
        ms=9,
        label=f"R + Delta R, eq. (37), Delta = {delta}",
    )
    ax.plot(
        fine_np,
        an["mu_f"][s] + gain_f * w_f,
        "r-",
        label=f"eq. (38) if tau_c = {tau_c:g} is practised",
    )
    ax.plot(
        [tau_c],
        [an["mu"][s, c0] + an["dr"][s, c0]],
        "*",
        color="gold",
        ms=16,
        mec="k",
        label="next task (the learner's max EISP)",
    )
    ax.set_ylabel("reward, eq. (44)")
    ax.set_title(
        f"Fig. 21: reward model after {n_before} policy updates ({task_name}, seed 0)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    axe.bar(
        taus_np,
        learner_eisp[s],
        width=0.8 * float(np.diff(taus_np).mean()),
        color="0.5",
    )
    axe.set_xlabel(f"task parameter tau ({task.units})")
    axe.set_ylabel("EISP, eq. (39)")
    axe.grid(alpha=0.3)
    figs = {"Fig. 21": save_figure(fig, out / "fig21_reward_model.png")}

    claims = [
        claim(
            f"the reward model with the learning-rate model predicts the rewards "
            f"after Delta = {delta} more updates (5.3)",
            bool(rmse_pred < rmse_same),
            f"RMS error of the eq. (38) prediction {rmse_pred:.4g} vs {rmse_same:.4g} "
            f"for 'no change'; predicted gain at the practised task "
            f"{gain_pred.mean():.4g} vs observed {gain_obs.mean():.4g} (mean over "
            f"{S} seeds)",
        )
    ]
    numbers = {
        "updates_before": n_before,
        "taus": taus_np,
        "observed": an["y"],
        "gp_mean": an["mu"],
        "gp_std": an["sd"],
        "delta_r": an["dr"],
        "eisp": an["eisp"],
        "chosen_tau": taus_np[chosen],
        "practised_tau": practised,
        "learner_eisp": learner_eisp,
        "our_choice_matches_learner_pct": 100 * agree,
        "rmse_eq38_prediction": rmse_pred,
        "rmse_no_change": rmse_same,
        "gain_predicted_mean": float(gain_pred.mean()),
        "gain_observed_mean": float(gain_obs.mean()),
        "lr_params": lrp,
        "study": hist.get("reused_from", str(out / "study")),
    }
    rollouts = int(np.asarray(hist["rollouts"])[:, -1].sum())
    summary = (
        f"after {n_before} updates: eq. (38) prediction RMS {rmse_pred:.4g} vs "
        f"no-change {rmse_same:.4g}; next task tau = {tau_c:g} (seed 0)"
    )
    return {
        "numbers": numbers,
        "comparisons": [],
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
        "studies": {"study": hist.get("reused_from", str(out / "study"))},
    }


def _optimum_learner(exp: str, task_name: str, o: dict, out: Path) -> dict:
    """5.1.2 (random order) and 5.1.3 (da Silva): each task learned to the optimum."""
    to_opt, n_tasks = int(o["to_optimum"]), int(o["tasks_learned"])
    init = int(o.get("init_updates") or INIT_UPDATES.get(task_name, 6))
    n_updates = init + to_opt * n_tasks
    if exp == "random-optima":
        cfg = learner_config(
            o,
            task_name,
            learner="random",
            delta=to_opt,
            csm_selection="all",
            n_updates=n_updates,
        )
    else:
        cfg = learner_config(
            o,
            task_name,
            learner="dasilva",
            dasilva_task_updates=to_opt,
            n_updates=n_updates,
        )
    res = run_or_load(make_spec(task_name, cfg, o), out / "study")
    first = updates_to_success(res["success_rate"])
    st = success_stats(first, n_updates)
    orders = task_order(res["task"], init, to_opt)
    sp = np.asarray(res["sp_exp"])
    S = sp.shape[0]
    _, inv, counts = np.unique(orders, axis=0, return_inverse=True, return_counts=True)
    inv = np.asarray(inv).reshape(-1)
    modal = int(np.argmax(counts))
    same = inv == modal
    figs = {}
    fig_no = "Fig. 14" if exp == "random-optima" else "Fig. 15"
    fig, ax = plt.subplots(figsize=(7, 4.2))
    _seed_band(ax, sp, "k", f"mean +- 1 std ({S} seeds)", n_lines=3)
    for b in range(n_tasks + 1):
        ax.axvline(init + b * to_opt + 0.5, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("policy updates")
    ax.set_ylabel("skill performance, eq. (32) with eq. (41)")
    what = (
        "random task order"
        if exp == "random-optima"
        else "da Silva et al. (spatio-temporal GP)"
    )
    ax.set_title(f"{fig_no}: {what}, each task {to_opt} updates ({task_name})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figs[fig_no] = save_figure(
        fig, out / f"{fig_no.replace('. ', '').lower()}_skill_performance.png"
    )

    is_bic = task_name == "ball_in_cup"
    comps, claims = [], []
    if exp == "random-optima":
        comps = [
            comparison(
                "runs with a successful CSM on every tau",
                THESIS["random_optima_success_pct"] if is_bic else None,
                st["succeeded_pct"],
                unit="%",
                better="higher",
            ),
            comparison(
                "fastest run: updates to success on every tau",
                THESIS["random_optima_fastest"] if is_bic else None,
                st["min"],
                unit="updates",
                better="lower",
            ),
        ]
        ok = np.isfinite(first)
        spread = float(np.ptp(first[ok])) if ok.sum() > 1 else None
        claims.append(
            claim(
                "the learning speed depends on the task order (5.1.2)",
                None if spread is None else bool(spread > 0 or ok.mean() < 1),
                f"{st['succeeded_pct']:.0f} % of {S} random orders succeeded; updates "
                f"to success range over {spread} among the successful ones",
            )
        )
    else:
        sp_same = sp[same, -1]
        claims.append(
            claim(
                "runs with the same task order can end with very different skill "
                "performance (5.1.3)",
                bool(same.sum() > 1 and np.ptp(sp_same) > 0.1)
                if same.sum() > 1
                else None,
                f"{int(same.sum())} of {S} seeds share the most common task order; "
                f"their final SP ranges {sp_same.min():.3f}..{sp_same.max():.3f}",
            )
        )
    numbers = {
        "n_updates": n_updates,
        "updates_to_success": st,
        "updates_to_success_per_seed": first,
        "final_sp_mean": float(sp[:, -1].mean()),
        "final_sp_std": float(sp[:, -1].std()),
        "final_success_pct": 100 * float(np.asarray(res["success_rate"])[:, -1].mean()),
        "task_orders_first_seeds": orders[:3],
        "modal_order": orders[np.argmax(same)],
        "modal_order_seeds": int(same.sum()),
        "distinct_orders": int(counts.size),
    }
    summary = (
        f"{st['succeeded_pct']:.0f} % of {S} seeds succeed on every tau within "
        f"{n_updates} updates; final SP {sp[:, -1].mean():.3f} +- {sp[:, -1].std():.3f};"
        f" order of seed 0: {orders[0].tolist()}"
    )
    rollouts = int(np.asarray(res["rollouts"])[:, -1].sum())
    return {
        "numbers": numbers,
        "comparisons": comps,
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
        "studies": {"study": str(out / "study")},
    }


def exp_active_vs_random(task_name: str, o: dict, out: Path) -> dict:
    """5.4: Algorithm 2 vs random task order (Figs. 22-23)."""
    U = int(o["updates"])
    results = {}
    for lr_name in ("active", "random"):
        cfg = learner_config(
            o, task_name, learner=lr_name, delta=int(o["delta"]), n_updates=U
        )
        results[lr_name] = run_or_load(make_spec(task_name, cfg, o), out / lr_name)
    S = int(o["seeds"])
    subsets = sorted({int(n) for n in o["report_seeds"] if 1 <= int(n) < S} | {S})
    by_n = {}
    for n in subsets:
        fa = updates_to_success(results["active"]["success_rate"][:n])
        fr = updates_to_success(results["random"]["success_rate"][:n])
        sa, sr_ = success_stats(fa, U), success_stats(fr, U)
        m = sa["median"]
        at = math.ceil(m) if m is not None else U
        sr_rand = 100 * np.asarray(results["random"]["success_rate"][:n, at - 1])
        sr_act = 100 * np.asarray(results["active"]["success_rate"][:n, at - 1])
        full_rand = 100 * (fr <= at)
        cens = lambda f: np.where(np.isfinite(f), f, U + 1.0)
        mw = mann_whitney_u(cens(fa), cens(fr))
        sp_a = np.asarray(results["active"]["sp_exp"][:n, at - 1])
        sp_r = np.asarray(results["random"]["sp_exp"][:n, at - 1])
        perm = permutation_test(sp_a, sp_r)
        std_a = float(np.asarray(results["active"]["sp_exp"][:n]).std(0).mean())
        std_r = float(np.asarray(results["random"]["sp_exp"][:n]).std(0).mean())
        by_n[str(n)] = {
            "active": sa,
            "random": sr_,
            "at_update": at,
            "at_update_is_active_median": m is not None,
            "random_success_rate_pct": float(sr_rand.mean()),
            "random_success_rate_ci": bootstrap_ci(sr_rand, np.mean),
            "active_success_rate_pct": float(sr_act.mean()),
            "random_all_success_pct": float(full_rand.mean()),
            "random_all_success_ci": bootstrap_ci(full_rand.astype(float), np.mean),
            "mann_whitney_updates": mw,
            "permutation_sp_at_update": perm,
            "sp_std_over_seeds_mean": {"active": std_a, "random": std_r},
            "final_sp": {
                k: [
                    float(np.asarray(results[k]["sp_exp"][:n, -1]).mean()),
                    float(np.asarray(results[k]["sp_exp"][:n, -1]).std()),
                ]
                for k in results
            },
        }
    figs = {}
    fig_no = "Fig. 23" if task_name == "basketball" else "Fig. 22"
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, color in (("active", "tab:blue"), ("random", "0.45")):
        plots.mean_band(
            ax1, np.asarray(results[k]["sp_exp"]), f"{k} ({S} seeds)", color
        )
        plots.mean_band(ax2, 100 * np.asarray(results[k]["success_rate"]), k, color)
    big = by_n[str(S)]
    if big["at_update_is_active_median"]:
        for ax in (ax1, ax2):
            ax.axvline(big["at_update"], color="tab:blue", ls="--", lw=1)
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("skill performance, eq. (32) with eq. (41)")
    ax1.set_title(f"{fig_no}: {task_name}, active (blue) vs random (grey), +-1 std")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_xlabel("policy updates")
    ax2.set_ylabel("task parameters with success (%)")
    ax2.set_ylim(-5, 105)
    ax2.grid(alpha=0.3)
    figs[fig_no] = save_figure(
        fig, out / f"{fig_no.replace('. ', '').lower()}_active_vs_random.png"
    )

    outcomes = outcome_analysis(results, int(cfg.n_init_updates))
    figs["outcomes"] = save_figure(
        outcome_figure(outcomes, task_name, S), out / "outcomes.png"
    )

    th_u = THESIS["active_updates"].get(task_name)
    th_r = THESIS["random_success_pct"].get(task_name)
    comps = []
    for n in subsets:
        b = by_n[str(n)]
        comps += [
            comparison(
                f"active: median updates to success on every tau ({n} seeds)",
                th_u,
                b["active"]["median"],
                b["active"]["median_ci"],
                "updates",
                "lower",
            ),
            comparison(
                f"random: success rate over tau at update {b['at_update']} ({n} seeds)"
                + (
                    ""
                    if b["at_update_is_active_median"]
                    else "; active never succeeded, so this is the last update"
                ),
                th_r,
                b["random_success_rate_pct"],
                b["random_success_rate_ci"],
                "%",
                "neutral",
            ),
        ]
    mw, perm = big["mann_whitney_updates"], big["permutation_sp_at_update"]
    faster = mw["p"] < 0.05 and mw["p_x_greater"] < 0.5  # fewer updates to success
    sp_worse = perm["p"] < 0.05 and perm["stat"] < 0  # lower SP at that update
    claims = [
        claim(
            "active learning learns faster on average (5.4)",
            # Mixed evidence (significantly faster to full success, but
            # significantly lower skill performance) is undecided, not support.
            None if S < MIN_SEEDS_FOR_TESTS or (faster and sp_worse) else bool(faster),
            f"Mann-Whitney on updates to success, {S} seeds per learner: "
            f"P(active > random) = {big['mann_whitney_updates']['p_x_greater']:.2f}, "
            f"p = {big['mann_whitney_updates']['p']:.3g}; SP at update "
            f"{big['at_update']}: active - random = "
            f"{big['permutation_sp_at_update']['stat']:.3f} "
            f"(permutation p = {big['permutation_sp_at_update']['p']:.3g})",
        ),
        claim(
            "active learning has smaller variance over runs (5.4)",
            None
            if S < MIN_SEEDS_FOR_TESTS
            else bool(
                big["sp_std_over_seeds_mean"]["active"]
                < big["sp_std_over_seeds_mean"]["random"]
            ),
            f"std of SP over seeds, averaged over updates: active "
            f"{big['sp_std_over_seeds_mean']['active']:.3f}, random "
            f"{big['sp_std_over_seeds_mean']['random']:.3f}",
        ),
    ]
    rollouts = sum(
        int(np.asarray(r["rollouts"])[:, -1].sum()) for r in results.values()
    )
    summary = (
        f"active: median {big['active']['median']} updates to success on every tau "
        f"(thesis {th_u}), {big['active']['succeeded_pct']:.0f} % of seeds; random at "
        f"update {big['at_update']}: {big['random_success_rate_pct']:.0f} % of tau "
        f"(thesis {th_r}); Mann-Whitney p = {big['mann_whitney_updates']['p']:.3g}"
    )
    return {
        "numbers": {"by_seed_count": by_n, "n_updates": U, "outcomes": outcomes},
        "comparisons": comps,
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
        "studies": {k: str(out / k) for k in results},
    }


STUCK, HIGH = 0.2, 0.8  # final success rates that split the seeds' outcomes


def outcome_analysis(results: dict, n_init: int) -> dict:
    """How the seeds end: the final success rate per seed, and what each group
    of seeds practised after the initial run (share of updates per tau)."""
    out: dict[str, Any] = {"stuck_below": STUCK, "high_from": HIGH}
    for k, r in results.items():
        sr = np.asarray(r["success_rate"])
        fin = sr[:, -1]
        tasks = np.asarray(r["task"])[:, n_init:]
        grid = np.asarray(r["tau_values"], float)
        groups = {
            "all": np.ones(fin.shape, bool),
            "stuck": fin < STUCK,
            "high": fin >= HIGH,
        }
        practised = {}
        for g, m in groups.items():
            t = tasks[m].reshape(-1)
            share = [float(np.mean(np.isclose(t, v))) if t.size else 0.0 for v in grid]
            practised[g] = share
        out[k] = {
            "final_success_quantiles": {
                str(q): float(np.quantile(fin, q)) for q in (0.1, 0.25, 0.5, 0.75, 0.9)
            },
            "final_success_per_seed": fin.tolist(),
            "stuck_pct": 100 * float(np.mean(groups["stuck"])),
            "high_pct": 100 * float(np.mean(groups["high"])),
            "stuck_best_success_mean": float(sr[groups["stuck"]].max(1).mean())
            if groups["stuck"].any()
            else None,
            "practised_share": practised,
            "tau_values": grid.tolist(),
        }
    return out


def outcome_figure(outcomes: dict, task_name: str, n_seeds: int):
    """Left: final success rate per seed; right: where each group practised."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    bins = np.linspace(0, 1, 11)
    colors = {"active": "tab:blue", "random": "tab:grey"}
    for k in ("active", "random"):
        if k not in outcomes:
            continue
        ax1.hist(
            outcomes[k]["final_success_per_seed"],
            bins=bins,
            alpha=0.6,
            color=colors[k],
            label=f"{k}: {outcomes[k]['stuck_pct']:.0f} % below {STUCK:.0%}, "
            f"{outcomes[k]['high_pct']:.0f} % from {HIGH:.0%}",
        )
    ax1.set_xlabel("success rate over tau after the last update")
    ax1.set_ylabel("seeds")
    ax1.set_title(f"{task_name}: how the {n_seeds} seeds end")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    styles = [
        ("active", "high", "tab:blue", "-", f"active, ended >= {HIGH:.0%}"),
        ("active", "stuck", "tab:red", "-", f"active, ended < {STUCK:.0%}"),
        ("random", "all", "tab:grey", "--", "random, all seeds"),
    ]
    for k, g, c, ls, lab in styles:
        if k in outcomes and any(outcomes[k]["practised_share"][g]):
            o = outcomes[k]
            ax2.plot(
                o["tau_values"],
                100 * np.asarray(o["practised_share"][g]),
                marker="o",
                color=c,
                ls=ls,
                label=lab,
            )
    ax2.set_xlabel("task parameter practised (after the initial run)")
    ax2.set_ylabel("share of policy updates (%)")
    ax2.set_title("where the practice went")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def exp_ablation(task_name: str, o: dict, out: Path) -> dict:
    """The thesis's hand-made choices, varied one at a time from Algorithm 2's."""
    U = int(o["updates"])
    variants = list(o["variants"])
    bad = [v for v in variants if v not in ABLATION_VARIANTS]
    if bad:
        raise SystemExit(
            f"error: unknown variants {bad}; choose from {list(ABLATION_VARIANTS)}"
        )
    if "baseline" not in variants:
        variants = ["baseline", *variants]
    reuse = [out.parent.parent / "active-vs-random" / task_name / "active"]
    res = {}
    for v in variants:
        kw = {"learner": "active", "delta": int(o["delta"]), "n_updates": U}
        kw.update(ABLATION_VARIANTS[v])
        cfg = learner_config(o, task_name, **kw)
        safe = v.replace("=", "_")
        res[v] = run_or_load(
            make_spec(task_name, cfg, o), out / safe, reuse if v == "baseline" else []
        )
    cens = lambda f: np.where(np.isfinite(f), f, U + 1.0)
    base_first = updates_to_success(res["baseline"]["success_rate"])
    base_sp = np.asarray(res["baseline"]["sp_exp"])[:, -1]
    rows = {}
    for v in variants:
        first = updates_to_success(res[v]["success_rate"])
        sp = np.asarray(res[v]["sp_exp"])[:, -1]
        row = {
            "updates_to_success": success_stats(first, U),
            "final_sp_mean": float(sp.mean()),
            "final_sp_std": float(sp.std()),
            "final_sp_ci": bootstrap_ci(sp, np.mean),
            "final_success_pct": 100
            * float(np.asarray(res[v]["success_rate"])[:, -1].mean()),
        }
        if v != "baseline":
            row["mann_whitney_vs_baseline"] = mann_whitney_u(
                cens(first), cens(base_first)
            )
            row["permutation_final_sp_vs_baseline"] = permutation_test(sp, base_sp)
        rows[v] = row
    figs = {}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.4))
    for i, v in enumerate(variants):
        y = np.asarray(res[v]["sp_exp"])
        x = np.arange(1, y.shape[1] + 1)
        ax1.plot(x, y.mean(0), color=f"C{i}", lw=2 if v == "baseline" else 1.2, label=v)
        f = cens(updates_to_success(res[v]["success_rate"]))
        jitter = np.random.default_rng(i).uniform(-0.2, 0.2, f.size)
        ax2.plot(np.full(f.size, i) + jitter, f, ".", color=f"C{i}", alpha=0.5)
        ax2.plot([i - 0.3, i + 0.3], [np.median(f)] * 2, "k-", lw=2)
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("mean skill performance, eq. (41)")
    ax1.set_title(f"Ablation of Algorithm 2's choices ({task_name})")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.axhline(U + 1, color="0.6", ls=":", lw=1)
    ax2.set_ylim(0, U + 2)
    ax2.text(len(variants) - 0.5, U + 1, "never", ha="right", va="bottom", fontsize=8)
    ax2.set_xticks(range(len(variants)), variants, rotation=30, ha="right", fontsize=8)
    ax2.set_ylabel("updates to success on every tau (per seed)")
    ax2.set_title("per seed (dots) and median (bar)")
    ax2.grid(alpha=0.3, axis="y")
    figs["ablation"] = save_figure(fig, out / "ablation.png")
    claims = []
    if "selection=all" in rows:
        a, b = rows["baseline"], rows["selection=all"]
        claims.append(
            claim(
                "fitting the CSM on the most recent sample of each of three regions "
                "works better than on all samples (6)",
                None
                if int(o["seeds"]) < MIN_SEEDS_FOR_TESTS
                else bool(a["final_sp_mean"] > b["final_sp_mean"]),
                f"final SP regions {a['final_sp_mean']:.3f} vs all "
                f"{b['final_sp_mean']:.3f} (permutation p = "
                f"{b['permutation_final_sp_vs_baseline']['p']:.3g}); median updates "
                f"to success {a['updates_to_success']['median']} vs "
                f"{b['updates_to_success']['median']}",
            )
        )
    S = int(o["seeds"])
    rollouts = sum(
        int(np.asarray(r["rollouts"])[:, -1].sum())
        for r in res.values()
        if "reused_from" not in r
    )
    summary = "; ".join(
        f"{v}: median {rows[v]['updates_to_success']['median']} updates, final SP "
        f"{rows[v]['final_sp_mean']:.3f}"
        for v in variants
    )
    return {
        "numbers": {"variants": rows, "n_updates": U, "n_seeds": S},
        "comparisons": [],
        "claims": claims,
        "figures": figs,
        "rollouts": rollouts,
        "summary": summary,
        "studies": {
            v: res[v].get("reused_from", str(out / v.replace("=", "_")))
            for v in variants
        },
    }


RUNNERS = {
    "csm-optima": exp_csm_optima,
    "learning-rate": exp_learning_rate,
    "reward-model": exp_reward_model,
    "random-optima": lambda t, o, out: _optimum_learner("random-optima", t, o, out),
    "dasilva": lambda t, o, out: _optimum_learner("dasilva", t, o, out),
    "active-vs-random": exp_active_vs_random,
    "ablation": exp_ablation,
}


# ------------------------------------------------------------------ the driver
def resolve_options(exp: str, args: argparse.Namespace) -> dict:
    """Preset of --scale, then the defaults, overridden by flags given."""
    o = dict(DEFAULTS)
    o.update(PRESETS[args.scale][exp])
    for k in (*OPTIONS[exp], *COMMON):
        v = getattr(args, k, None)
        if v is not None and v is not False:
            o[k] = v
    if o.get("n_best") is None and "n_best" in OPTIONS[exp]:
        o["n_best"] = min(int(o["rollouts"]), 10)  # as the learners' default
    return o


def equivalent_command(exp: str, task: str, o: dict, out: str, scale: str) -> str:
    """The single-experiment command line that reproduces ``exp`` on ``task``."""
    parts = [
        "python",
        "scripts/thesis_experiments.py",
        exp,
        "--task",
        task,
        "--scale",
        scale,
    ]
    for k in (*OPTIONS[exp], *COMMON):
        v = o.get(k)
        if v is None or v is False:
            continue
        if k == "toy_params" and task != "toy":
            continue
        flag = "--" + k.replace("_", "-")
        if v is True:
            parts.append(flag)
        elif isinstance(v, (list, tuple)):
            parts += [flag, *map(str, v)]
        else:
            parts += [flag, str(v)]
    parts += ["--out", out]
    return shlex.join(parts)


def sequential_rollouts(exp: str, task, o: dict, n_taus: int | None = None):
    """(count, worlds) of the batched rollouts an experiment runs one after another.

    A PoWER experiment runs per update one batch of exploratory rollouts and
    one of the mean policies; a learner study per update one batch of PoWER
    rollouts and one evaluation of the CSM on tau_eval (``learners._step``),
    after one evaluation of the demo (``Learner.init``).
    """
    K, N, S = len(task.tau_values), int(o["rollouts"]), int(o["seeds"])
    init = int(o.get("init_updates") or INIT_UPDATES.get(task.name, 6))

    def study(n_updates):
        return [(1, S * K), (n_updates, S * N), (n_updates, S * K)]

    if exp in ("csm-optima", "learning-rate"):
        T = n_taus or (6 if exp == "csm-optima" else int(o["n_taus"]))
        U = int(o["updates"])
        out = [(1, S * T), (U, S * T * N), (U, S * T)]
        return out + ([(1, S * 3 * K)] if exp == "csm-optima" else [])
    if exp == "reward-model":
        return study(init + int(o["delta"]) * (int(o["blocks"]) + 1))
    if exp in ("random-optima", "dasilva"):
        return study(init + int(o["to_optimum"]) * int(o["tasks_learned"]))
    if exp == "active-vs-random":
        return 2 * study(int(o["updates"]))
    n = len([v for v in o["variants"] if v != "baseline"]) + 1
    return n * study(int(o["updates"]))


def estimate(
    exp: str,
    task,
    o: dict,
    step_ms: float = 0.8,
    world_us: float = 0.12,
    skip: tuple[str, ...] = (),
    n_taus: int | None = None,
) -> dict:
    """Rollouts, physics steps, programs and a rollout-time estimate (s).

    Time model: one physics step of a batch of B worlds takes
    ``step_ms + B * world_us / 1000`` ms (MJX on one H100, 7-joint arm scene,
    ``../shared/NOTES.md``: latency-bound below a few thousand worlds), and the
    batches of ``sequential_rollouts`` run one after another. Compilation is
    not included.

    Args:
      skip: parts served by another experiment's results: ``"baseline"``
        (ablation's baseline, reward-model's study) or ``"power"`` (PoWER runs
        shared with csm-optima).
    """
    seq = sequential_rollouts(exp, task, o, n_taus)
    programs = {"active-vs-random": 2}.get(exp, 1)
    if exp == "ablation":
        programs = len(seq) // 3
    if "baseline" in skip and exp in ("reward-model", "ablation"):
        seq, programs = seq[3:], programs - 1
    if "power" in skip:
        seq, programs = [], 0
    r = sum(c * b for c, b in seq)
    n_steps = steps_per_rollout(task)
    t = sum(c * n_steps * (step_ms + b * world_us / 1000.0) / 1000.0 for c, b in seq)
    return {
        "rollouts": int(r),
        "physics_steps": int(r * n_steps),
        "sequential_rollouts": int(sum(c for c, _ in seq)),
        "programs": int(programs),
        "rollout_time_s": float(t) if n_steps else 0.0,
    }


def _learner_fields(o: dict) -> tuple:
    return tuple(
        o.get(k)
        for k in ("init_updates", "delta", "rollouts", "gp_steps", "gp_restarts")
    ) + tuple(o[k] for k in COMMON)


def reuses_active_study(exp: str, task_name: str, args) -> bool:
    """Whether reward-model / ablation will reuse active-vs-random's active study."""
    if exp not in ("reward-model", "ablation"):
        return False
    o, a = resolve_options(exp, args), resolve_options("active-vs-random", args)
    path = Path(args.out) / "active-vs-random" / task_name / "result.json"
    if args.exp != "all" and not path.exists():
        return False
    if _learner_fields(o) != _learner_fields(a) or int(a["seeds"]) < int(o["seeds"]):
        return False
    if exp == "ablation":
        return int(o["updates"]) == int(a["updates"])
    init = int(o.get("init_updates") or INIT_UPDATES.get(task_name, 6))
    return int(a["updates"]) >= init + int(o["delta"]) * (int(o["blocks"]) + 1)


def shared_power_taus(task_name: str, args) -> np.ndarray | None:
    """With ``all``: csm-optima's and learning-rate's taus of a task, if they can share."""
    if args.exp != "all" or task_name != args.task[0]:
        return None
    oc = resolve_options("csm-optima", args)
    ol = resolve_options("learning-rate", args)
    task = get_task(task_name, oc)
    if _power_key(task, oc) != _power_key(task, ol):
        return None
    both = np.concatenate(
        [power_taus("csm-optima", task, oc), power_taus("learning-rate", task, ol)]
    )
    return np.unique(both)


def run_experiment(exp: str, task_name: str, args: argparse.Namespace) -> dict | None:
    """Runs one experiment on one task and writes its folder; returns result.json."""
    o = resolve_options(exp, args)
    out = Path(args.out) / exp / task_name
    task = get_task(task_name, o)
    cmd = equivalent_command(exp, task_name, o, args.out, args.scale)
    if args.dry_run:
        skip, n_taus = [], None
        if reuses_active_study(exp, task_name, args):
            skip.append("baseline")
        shared = shared_power_taus(task_name, args)
        if shared is not None and exp == "csm-optima":
            n_taus = len(shared)
        if shared is not None and exp == "learning-rate":
            skip.append("power")
        est = estimate(
            exp, task, o, args.step_ms, args.world_us, tuple(skip), n_taus=n_taus
        )
        note = f"  (reuses {', '.join(skip)})" if skip else ""
        print(
            f"{exp:17s} {task_name:12s} rollouts {est['rollouts']:>9,d}  physics "
            f"steps {est['physics_steps']:>13,d}  sequential batches "
            f"{est['sequential_rollouts']:>4d}  ~{est['rollout_time_s']:6.0f} s  "
            f"programs {est['programs']}{note}"
        )
        print(f"    {cmd}")
        return est
    config = {k: o[k] for k in (*OPTIONS[exp], *COMMON)}
    config["task_kwargs"] = task_kwargs(task_name, o)
    path = out / "result.json"
    earlier = None  # a finished result this run re-analyses
    if path.exists() and not args.force:
        old = json.loads(path.read_text())
        new_cfg = jsonable(config)
        changed = {
            k
            for k in set(new_cfg) | set(old.get("config", {}))
            if new_cfg.get(k) != old.get("config", {}).get(k)
        }
        if not changed and not args.reanalyse:
            print(f"[{exp}/{task_name}] already done: {path}")
            return old
        if not changed <= REANALYSABLE:
            raise SystemExit(
                f"error: {path} was made with other settings ({', '.join(sorted(changed))});"
                " pass --force or another --out"
            )
        # New analysis code (--reanalyse), or only which variants or seed
        # subsets are reported changed: analyse again; each study folder is
        # reused where its own settings match, and the earlier run stays on record.
        why = ", ".join(sorted(changed)) + " changed" if changed else "--reanalyse"
        print(f"[{exp}/{task_name}] {why}: analysing again")
        earlier = old
    if args.force and out.exists():
        for p in out.glob("*"):
            if p.is_file():
                p.unlink()
            else:
                import shutil

                shutil.rmtree(p)
    print(f"[{exp}/{task_name}] {cmd}")
    t0 = time.perf_counter()
    body = RUNNERS[exp](task_name, o, out)
    wall = time.perf_counter() - t0
    result = {
        "experiment": exp,
        "thesis_section": SECTIONS[exp],
        "task": task_name,
        "command": shlex.join(["python", "scripts/thesis_experiments.py", *args.argv]),
        "equivalent_command": cmd,
        "config": config,
        "seeds": {
            "base_seed": int(o["seed"]),
            "n_seeds": int(o["seeds"]),
            "key_of_seed_i": "jax.random.fold_in(PRNGKey(base_seed), i)",
        },
        "versions": study_mod.versions(),
        "device": study_mod.device_info(),
        "wall_time_s": wall,
        "physics_steps_per_rollout": steps_per_rollout(task),
        **body,
    }
    if earlier is not None:
        # The studies it reused took their time in earlier runs: the wall time
        # is theirs plus this run's, and each earlier run is kept on record.
        result["wall_time_s"] = wall + float(earlier.get("wall_time_s", 0.0))
        result["earlier_runs"] = [
            *earlier.get("earlier_runs", []),
            {
                k: earlier.get(k)
                for k in ("command", "config", "device", "versions", "wall_time_s")
            },
        ]
    write_json(path, result)
    print(
        f"[{exp}/{task_name}] {body['summary']}  ({wall:.1f} s, {body['rollouts']:,d} rollouts)"
    )
    return result


def _add_common(p: argparse.ArgumentParser, exp: str | None) -> None:
    p.add_argument(
        "--task",
        nargs="+",
        choices=TASK_NAMES,
        default=["ball_in_cup"],
        help="one or more tasks (each gets OUT/<experiment>/<task>/)",
    )
    p.add_argument(
        "--scale",
        choices=["small", "budget", "full"],
        default="full",
        help="size preset: small = tiny CPU sizes; full = the brief's GPU sizes; "
        "budget = full cut to about 8 minutes of GPU rollouts (see --dry-run)",
    )
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--seed", type=int, default=None, help="base seed (default 0)")
    p.add_argument("--horizon", type=float, default=None, help="episode length, s")
    p.add_argument("--batch-mode", choices=["auto", "vmap", "map"], default=None)
    p.add_argument(
        "--backend",
        choices=["mjx", "c"],
        default=None,
        help="physics: MJX (GPU) or MuJoCo C through a callback (CPU)",
    )
    p.add_argument(
        "--toy-params",
        type=int,
        default=None,
        help="policy size of the toy task (default 4)",
    )
    p.add_argument("--force", action="store_true", help="recompute finished results")
    p.add_argument(
        "--reanalyse",
        action="store_true",
        help="analyse finished studies again (new analysis code), reusing them",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan (commands, rollouts) without running",
    )
    p.add_argument(
        "--cache-dir", default=None, help="JAX persistent compilation cache folder"
    )
    p.add_argument(
        "--step-ms",
        type=float,
        default=0.8,
        help="--dry-run time model: ms per physics step of a small batch",
    )
    p.add_argument(
        "--world-us",
        type=float,
        default=0.12,
        help="--dry-run time model: extra us per step per world in the batch",
    )
    if exp is None:
        p.add_argument(
            "--every-task",
            action="store_true",
            help="run the ball-in-a-cup-only experiments on every task too",
        )
        return
    opts = OPTIONS[exp]
    p.add_argument("--seeds", type=int, default=None, help="independent runs")
    helps = {
        "updates": "policy updates (PoWER iterations) per run",
        "rollouts": "PoWER rollouts per update",
        "n_best": "PoWER importance sampler: best n rollouts",
        "init_updates": "PoWER updates on tau0 first (default 6 / 5 per task)",
        "delta": "PoWER updates per selected task (Delta)",
        "gp_steps": "Adam steps per reward-GP fit",
        "gp_restarts": "restarts per reward-GP fit",
        "chunk": "updates per checkpoint (default: a divisor in 5..10)",
        "n_taus": "task parameters spread over the range",
        "blocks": "task blocks of Algorithm 2 before the snapshot",
        "to_optimum": "PoWER updates per task ('to the optimum')",
        "tasks_learned": "tasks learned after the initial one",
    }
    for k, h in helps.items():
        if k in opts:
            p.add_argument("--" + k.replace("_", "-"), type=int, default=None, help=h)
    if "fit_csm_hyper" in opts:
        p.add_argument(
            "--fit-csm-hyper",
            action="store_true",
            help="fit the CSM GP's hyper-parameters by evidence",
        )
    if "report_seeds" in opts:
        p.add_argument(
            "--report-seeds",
            type=int,
            nargs="+",
            default=None,
            help="also report statistics of the first n seeds (thesis: 5)",
        )
    if "variants" in opts:
        p.add_argument(
            "--variants",
            nargs="+",
            default=None,
            help=f"subset of {list(ABLATION_VARIANTS)}",
        )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="thesis_experiments.py",
        description="Regenerate the experiments of the thesis's chapter 5.",
    )
    sub = p.add_subparsers(dest="exp", required=True)
    for exp in EXPERIMENTS:
        s = sub.add_parser(exp, help=f"thesis section {SECTIONS[exp]}")
        _add_common(s, exp)
    a = sub.add_parser("all", help="every experiment in sequence (sizes from --scale)")
    _add_common(a, None)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    if args.cache_dir:
        jax.config.update("jax_compilation_cache_dir", args.cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    plan = []
    if args.exp == "all":
        for exp in EXPERIMENTS:
            tasks = (
                args.task
                if (args.every_task or exp not in FIRST_TASK_ONLY)
                else args.task[:1]
            )
            plan += [(exp, t) for t in tasks]
    else:
        plan = [(args.exp, t) for t in args.task]
    if not args.dry_run:
        for t in dict.fromkeys(args.task):
            shared = shared_power_taus(t, args)
            done = all(
                (Path(args.out) / e / t / "result.json").exists()
                for e in ("csm-optima", "learning-rate")
            )
            if shared is not None and not done:
                o = resolve_options("csm-optima", args)
                print(f"[power/{t}] PoWER from the demo on tau = {shared.tolist()}")
                power_runs(get_task(t, o), shared, o)
    keys = ("rollouts", "physics_steps", "sequential_rollouts", "programs")
    total = dict.fromkeys((*keys, "rollout_time_s"), 0)
    for exp, t in plan:
        r = run_experiment(exp, t, args)
        if args.dry_run:
            for k in total:
                total[k] += r[k]
    if args.dry_run:
        print(
            f"total: {total['rollouts']:,d} rollouts, {total['physics_steps']:,d} "
            f"physics steps, {total['sequential_rollouts']} sequential batches, "
            f"~{total['rollout_time_s']:.0f} s of rollouts by the time model "
            f"(--step-ms {args.step_ms}, --world-us {args.world_us}), "
            f"{total['programs']} programs to compile (not included)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
