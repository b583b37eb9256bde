"""Results as tidy rows (CSV, pandas) and the learned CSM's policy of a study.

``to_rows(results)`` turns ``study.load_results`` into columns with one row per
seed x policy update x task parameter of the evaluation grid; ``aicsm-jax
export DIR --format csv`` writes them, ``load_results(DIR, as_frame=True)``
returns them as a pandas DataFrame.

Columns: ``task``, ``learner``, ``base_seed``, ``seed`` (run index i; its key
is ``fold_in(PRNGKey(base_seed), i)``), ``update`` (1-based policy update),
``tau`` (task parameter, task units), ``reward_exp`` (eq. 41) and
``reward_lin`` (eq. 44) of the CSM at ``tau`` after that update,
``task_practised`` (the task parameter the update practised), ``sp_exp`` and
``sp_lin`` (skill performance over the grid, eq. 32) and ``success_rate``
(fraction of the grid where the CSM succeeds) after that update. A task whose
tau is a vector of k components (``tau_values`` of shape (K, k)) gets
``tau_0 .. tau_{k-1}`` and ``task_practised_0 .. task_practised_{k-1}`` in
place of ``tau`` and ``task_practised`` (``columns(results)`` lists them).

Success is recorded per update over the whole grid, not per task parameter:
the history keeps no per-tau success flag, and it cannot be derived from the
rewards (eq. (41) mixes the miss distance with the arm's speed), so there is no
per-row ``success`` column.
"""

from __future__ import annotations

import csv
import io
from numbers import Integral, Real

import numpy as np

COLUMNS = (
    "task",
    "learner",
    "base_seed",
    "seed",
    "update",
    "tau",
    "reward_exp",
    "reward_lin",
    "task_practised",
    "sp_exp",
    "sp_lin",
    "success_rate",
)


def _check_results(results, fn: str) -> None:
    """Raises TypeError unless ``results`` is ``load_results``'s dict (one line,
    naming the function and the argument)."""
    if type(results).__name__ == "DataFrame":
        raise TypeError(
            f"export.{fn}: results must be load_results(DIR)'s dict, got a DataFrame "
            "(load_results(..., as_frame=True) holds the rows already: use "
            "frame.to_csv(), or load without as_frame)"
        )
    need = ("meta", "reward_exp", "tau_values")
    if not isinstance(results, dict):
        raise TypeError(
            f"export.{fn}: results must be load_results(DIR)'s dict, got "
            f"{type(results).__name__}"
        )
    lacking = [k for k in need if k not in results]
    if lacking:
        raise TypeError(
            f"export.{fn}: results must be load_results(DIR)'s dict; this one "
            f"lacks {lacking}"
        )


def _tau_dims(results: dict) -> int | None:
    """None for a scalar tau, else its number of components k."""
    taus = np.asarray(results["tau_values"])
    K = np.shape(results["reward_exp"])[-1]
    if taus.shape == (K,):
        return None
    if taus.ndim == 2 and taus.shape[0] == K:
        return int(taus.shape[1])
    raise ValueError(f"tau_values has shape {taus.shape}, expected ({K},) or ({K}, k)")


def columns(results: dict) -> tuple[str, ...]:
    """The column names of ``to_rows(results)``, in order: ``COLUMNS`` for a
    scalar tau; for k components, ``tau_j`` and ``task_practised_j`` instead."""
    _check_results(results, "columns")
    k = _tau_dims(results)
    if k is None:
        return COLUMNS
    out: list[str] = []
    for c in COLUMNS:
        out += [f"{c}_{j}" for j in range(k)] if c in ("tau", "task_practised") else [c]
    return tuple(out)


def to_rows(results: dict) -> dict[str, np.ndarray]:
    """Tidy columns (see the module docstring) of a ``load_results`` dict.

    Returns:
      dict column -> (S * U * K,) array, rows ordered by seed, update, tau;
      its keys are ``columns(results)`` in that order.

    Raises:
      ValueError: ``tau_values`` that do not match the grid of the rewards.
      TypeError: ``results`` that is not ``load_results``'s dict.
    """
    _check_results(results, "to_rows")
    meta = results["meta"]
    r_exp = np.asarray(results["reward_exp"])  # (S, U, K)
    S, U, K = r_exp.shape
    k = _tau_dims(results)
    taus = np.asarray(results["tau_values"], np.float64).reshape(K, -1)
    seed, update, tau_i = np.meshgrid(
        np.arange(S), np.arange(1, U + 1), np.arange(K), indexing="ij"
    )
    tau_i = tau_i.reshape(-1)

    def per_update(name, j=None):  # (S, U) or (S, U, k)[..., j] -> one per row
        v = np.asarray(results[name])[:, :U]
        return np.repeat((v if j is None else v[..., j]).reshape(-1), K)

    n = S * U * K
    if k is None:
        tau = {"tau": taus[tau_i, 0]}
        practised = {"task_practised": per_update("task").astype(np.float64)}
    else:
        tau = {f"tau_{j}": taus[tau_i, j] for j in range(k)}
        practised = {
            f"task_practised_{j}": per_update("task", j).astype(np.float64)
            for j in range(k)
        }
    return {
        "task": np.full(n, meta["spec"]["task"]),
        "learner": np.full(n, meta["spec"]["learner"]["learner"]),
        "base_seed": np.full(n, int(meta["spec"]["seed"])),
        "seed": seed.reshape(-1),
        "update": update.reshape(-1),
        **tau,
        "reward_exp": r_exp.reshape(-1).astype(np.float64),
        "reward_lin": np.asarray(results["reward_lin"]).reshape(-1).astype(np.float64),
        **practised,
        "sp_exp": per_update("sp_exp").astype(np.float64),
        "sp_lin": per_update("sp_lin").astype(np.float64),
        "success_rate": per_update("success_rate").astype(np.float64),
    }


def to_frame(results: dict):
    """``to_rows`` as a pandas DataFrame (pandas is imported only here)."""
    _check_results(results, "to_frame")
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(
            "as_frame=True needs pandas, which aicsm_jax does not install: "
            "pip install pandas (or use aicsm_jax.export.to_rows, plain numpy)"
        ) from None
    return pd.DataFrame(to_rows(results), columns=list(columns(results)))


def _fmt(v) -> str:
    if isinstance(v, float | np.floating):
        return repr(float(v))  # shortest string that reads back to the same float
    return str(v)


def to_csv(results: dict) -> str:
    """``to_rows`` as CSV text with a header line."""
    _check_results(results, "to_csv")
    cols = to_rows(results)
    names = columns(results)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*(cols[c] for c in names), strict=True):
        w.writerow([_fmt(v) for v in row])
    return buf.getvalue()


def csm_policy(
    results: dict, seed: int, tau: float, task=None, *, allow_code: bool = False
) -> np.ndarray:
    """The policy theta (P,) the learned CSM of run ``seed`` predicts at ``tau``.

    The CSM is fitted on the saved database of that seed (``db_*`` of
    ``results.npz``) as the learner fits it (``Learner.csm_thetas``), so at
    the grid's task parameters it gives the policies whose rewards the last
    update of the history records. With ``fit_csm_hyper`` the refit draws its
    restarts from ``PRNGKey(0)``, not the learner's key, and may differ.

    Args:
      results: ``study.load_results`` of a study.
      seed: run index in [0, n_seeds).
      tau: task parameter, in the task's range (task units).
      task: the study's task, if already built (a study of a task object needs it).
      allow_code: build a user task ``"module:factory"`` the study's config
        names (imports and runs that module); without it such a study needs
        ``task``: a results folder never runs code on its own.

    Raises:
      ValueError: no saved database (a study of an older version), a seed or
        tau out of range; a user task's factory without ``allow_code``.
    """
    import jax

    from aicsm_jax import csm
    from aicsm_jax.learners import Learner
    from aicsm_jax.spec import DB_KEYS, StudySpec
    from aicsm_jax.tasks import load_recorded_task

    _check_results(results, "csm_policy")
    missing = [k for k in DB_KEYS.values() if k not in results]
    if missing:
        raise ValueError(
            "this study's results.npz holds no CSM database (it was written by an "
            "older aicsm_jax); run the study again to render its skill"
        )
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise TypeError(f"export.csm_policy: seed must be an integer, got {seed!r}")
    if isinstance(tau, bool) or not isinstance(tau, Real) or not np.isfinite(tau):
        raise TypeError(
            f"export.csm_policy: tau must be a finite real number, got {tau!r}"
        )
    n_seeds = results["db_taus"].shape[0]
    if not 0 <= seed < n_seeds:
        raise ValueError(f"seed must lie in [0, {n_seeds - 1}], got {seed}")
    spec = StudySpec.from_json(results["meta"]["spec"])
    if task is None:  # a task object: pass it
        task = load_recorded_task(
            spec.task, spec.task_kwargs, allow_code=allow_code, where="its config.json"
        )
    learner = Learner(task, spec.learner)
    if not (task.tau_low - 1e-6 <= tau <= task.tau_high + 1e-6):
        raise ValueError(
            f"tau must lie in [{task.tau_low:g}, {task.tau_high:g}] {task.units}, "
            f"got {tau:g}"
        )
    db = saved_database(results, seed=seed)
    model = csm.fit(jax.random.PRNGKey(0), learner.csm_cfg, db)
    theta = np.asarray(
        csm.predict(learner.csm_cfg, model, np.float32(tau)[None]), np.float32
    )
    if not np.isfinite(theta).all():
        raise ValueError(
            f"the CSM of seed {seed} gives a non-finite policy at tau = {tau:g}: "
            "its database (db_*) was damaged or edited"
        )
    return theta


def saved_database(results: dict, block: int | None = None, seed: int | None = None):
    """Every seed's saved policy database (``db_*`` of ``results.npz``) as one
    ``csm.Database`` with a leading seed axis (S, ...), or with ``seed`` that
    seed's alone (no seed axis; only its rows are read): as the study ended,
    or, with ``block``, as it was when the learner had committed blocks
    0..block (later entries masked out, ``count = block + 1``)."""
    import jax
    import jax.numpy as jnp

    from aicsm_jax import csm
    from aicsm_jax.spec import DB_KEYS

    _check_results(results, "saved_database")
    rows = slice(None) if seed is None else slice(seed, seed + 1)
    arrays = {f: np.asarray(results[k][rows]) for f, k in DB_KEYS.items()}
    stamp = arrays["stamp"]
    if block is None:
        count = stamp.max(axis=1) + 1
    else:
        kept = stamp <= block
        arrays["valid"] = arrays["valid"] & kept
        arrays["stamp"] = np.where(kept, stamp, -1)
        count = np.full(stamp.shape[0], block + 1)
    db = csm.Database(
        **{f: jnp.asarray(a) for f, a in arrays.items()},
        count=jnp.asarray(count.astype(np.int32)),
    )
    return db if seed is None else jax.tree.map(lambda a: a[0], db)
