"""``results.npz``: the histories of the finished chunks and the CSM databases.

Each ``History`` field is one (seeds, updates, ...) array; ``db_*`` hold each
seed's CSM database after the last finished chunk (``DB_KEYS``, and the
selection mask ``db_mask``); ``tau_values`` the task grid, ``meta_json`` the
config as written with them, ``fingerprint`` the study's. Results written
before divergence was recorded read with the counts as zeros and
``divergence_recorded`` False.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import csm
from aicsm_jax.io import UnsafeFileError, read_npz
from aicsm_jax.learners import History, Learner
from aicsm_jax.results.exceptions import ResultsError, check_folder_arg
from aicsm_jax.results.study_config import load_config, no_fingerprint
from aicsm_jax.spec import DB_KEYS, FORMAT_VERSION, StudySpec

# The members of results.npz (results_arrays, db_arrays); nothing else is read.
RESULTS_MEMBERS = frozenset(
    (*History._fields, "format_version", "fingerprint", "tau_values", "meta_json")
    + (*DB_KEYS.values(), "db_mask")
)


def results_arrays(chunks: list[dict], meta: dict) -> dict:
    """The histories of ``chunks`` (each a ``History._asdict()``) and the meta."""
    arrays = {
        k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields
    }
    arrays["format_version"] = np.int32(FORMAT_VERSION)
    arrays["fingerprint"] = np.str_(meta["fingerprint"])
    arrays["tau_values"] = np.asarray(meta["tau_values"], np.float32)
    arrays["meta_json"] = np.frombuffer(
        json.dumps(meta, default=str).encode(), np.uint8
    )
    return arrays


def csm_database(learner: Learner, state) -> csm.Database:
    """Per seed, the database of the CSM the learner evaluated at its last update.

    Mid-block the current policy of the task being practised is the CSM's
    newest sample but not yet in ``state.db`` (``learners`` module doc); it is
    added here, so the CSM of the database is the one whose rewards the last
    row of the history holds.
    """

    def one(s):
        prov = csm.add(
            s.db, learner.tau_vector(learner.tau_eval[s.task_idx]), s.power.theta
        )
        committed = s.update == s.block_end
        return jax.tree.map(lambda a, b: jnp.where(committed, a, b), s.db, prov)

    return jax.vmap(one)(state)


def db_arrays(learner: Learner, state, n_seeds: int) -> dict:
    """The ``db_*`` members: the first ``n_seeds`` runs' CSM databases."""
    db = jax.device_get(csm_database(learner, state))
    mask = jax.vmap(lambda d: csm.selection_mask(learner.csm_cfg, d))(db)
    out = {key: np.asarray(getattr(db, f))[:n_seeds] for f, key in DB_KEYS.items()}
    out["db_mask"] = np.asarray(mask)[:n_seeds]
    return out


def load_results(
    out_dir: str | os.PathLike,
    allow_incomplete: bool = False,
    as_frame: bool = False,
    *,
    _min_updates: int | None = None,
    _meta: dict | None = None,
):
    """Returns the histories of a study folder as numpy arrays, plus its meta.

    Args:
      out_dir: the study's folder.
      allow_incomplete: also return an unfinished study's finished chunks.
      as_frame: return a pandas DataFrame of tidy rows instead
        (``aicsm_jax.export.to_rows``; needs pandas).

    Returns:
      A dict of (seeds, updates, ...) arrays (``History`` fields), the CSM
      databases ``db_*`` (seeds, capacity, ...), ``tau_values`` and ``meta``
      (the config), or a DataFrame with ``as_frame``.

    Raises:
      ResultsError: missing, truncated or foreign-version files, results of
        another study or with fewer updates than the config records, or
        (unless ``allow_incomplete``) a study that has not finished.
    """
    check_folder_arg(out_dir, "load_results")
    meta = load_config(out_dir) if _meta is None else _meta
    if "fingerprint" not in meta:
        raise ResultsError(no_fingerprint(out_dir))
    path = Path(out_dir) / "results.npz"
    arrays = _read(path, out_dir)
    got = str(arrays["fingerprint"]) if "fingerprint" in arrays else None
    if got != meta["fingerprint"]:
        raise ResultsError(
            f"{path} is from another study (fingerprint {got}) than "
            f"config.json ({meta['fingerprint']})"
        )
    need = int(meta["updates_done"]) if _min_updates is None else _min_updates
    _check_arrays(path, arrays, StudySpec.from_json(meta["spec"]), need)
    _check_grid(path, arrays, meta, need)
    if not allow_incomplete and not meta.get("complete", False):
        raise ResultsError(
            f"the study in {out_dir} is unfinished ({meta.get('updates_done')} updates "
            "done); resume it with --resume"
        )
    arrays["meta"] = meta
    if as_frame:
        from aicsm_jax.export import to_frame

        return to_frame(arrays)
    return arrays


def _read(path: Path, out_dir) -> dict:
    """The members of ``path``, migrated to today's format and its version checked."""
    if not path.exists():  # anything else there is refused by read_npz
        raise ResultsError(f"no results in {out_dir}: {path.name} is missing")
    try:  # known members only, each no larger than the file (io.read_npz)
        arrays = read_npz(path, RESULTS_MEMBERS.__contains__)
    except UnsafeFileError as e:
        raise ResultsError(str(e)) from None
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as e:
        raise ResultsError(f"{path} is unreadable or truncated: {e}") from e
    arrays = _divergence_fields(arrays)
    missing = [k for k in (*History._fields, "format_version") if k not in arrays]
    if missing:
        raise ResultsError(f"{path} lacks {missing}: not an aicsm_jax results file")
    if int(arrays["format_version"]) != FORMAT_VERSION:
        raise ResultsError(
            f"{path} has format version {int(arrays['format_version'])}; this "
            f"aicsm_jax reads version {FORMAT_VERSION}"
        )
    return arrays


def _divergence_fields(arrays: dict) -> dict:
    """Results written before divergence was recorded: the counts as zeros
    (each seed, update and task parameter) and ``divergence_recorded`` False,
    which the totals read as "not recorded" (``analysis.divergence_totals``)."""
    keys = ("diverged_power", "diverged_eval")
    if all(k in arrays for k in keys) or "reward_exp" not in arrays:
        return {**arrays, "divergence_recorded": np.bool_(True)}
    shape = np.shape(arrays["reward_exp"])
    return {
        **arrays,
        "diverged_power": np.zeros(shape, np.int32),
        "diverged_eval": np.zeros(shape, bool),
        "divergence_recorded": np.bool_(False),
    }


def _check_arrays(path: Path, arrays: dict, spec: StudySpec, need: int) -> None:
    """Refuses histories of the wrong shape, dtype or with non-finite metrics."""
    S = spec.n_seeds
    have = arrays["sp_exp"].shape[1] if arrays["sp_exp"].ndim == 2 else -1
    if have < need:
        raise ResultsError(
            f"{path} holds {have} policy updates but {need} are done by the "
            "study's config and checkpoint: the folder was modified by hand"
        )
    U = arrays["sp_exp"].shape[1]
    for k in History._fields:
        a = arrays[k]
        if a.dtype.kind not in "fiub" or a.shape[:2] != (S, U):
            raise ResultsError(
                f"{path}: {k} has shape {a.shape} and dtype {a.dtype}; expected "
                f"numbers of shape ({S}, {U}, ...) ({S} seeds, {U} updates): the "
                "file was damaged or edited"
            )
    for k in ("sp_exp", "sp_lin", "success_rate", "reward_exp", "reward_lin"):
        bad = ~np.isfinite(arrays[k][:, :need])
        if bad.any():
            i = tuple(int(j[0]) for j in np.nonzero(bad))
            raise ResultsError(
                f"{path}: {k} is {arrays[k][i]} at seed {i[0]}, update {i[1] + 1}; "
                "a study's metrics are finite: the file was damaged or edited"
            )


def _check_grid(path: Path, arrays: dict, meta: dict, need: int) -> None:
    """Refuses a task grid other than the config's and task parameters outside
    it, then checks the CSM databases (``_check_db``)."""
    try:
        grid = np.asarray(meta.get("tau_values"), np.float64)
    except (TypeError, ValueError):
        grid = np.zeros(0)
    if grid.ndim == 1:
        grid = grid[:, None]
    if grid.ndim != 2 or grid.size == 0 or not np.isfinite(grid).all():
        raise ResultsError(
            f"{path.parent}/config.json records no finite task grid (tau_values): "
            "the file was damaged or edited"
        )
    tv = arrays.get("tau_values")
    if tv is not None and (
        tv.dtype.kind not in "fiu"
        or tv.reshape(len(tv), -1).shape != grid.shape
        or not np.allclose(tv.reshape(grid.shape), grid, rtol=0, atol=1e-4)
    ):
        raise ResultsError(
            f"{path}: tau_values differ from config.json's task grid: the file was "
            "damaged or edited"
        )
    lo, hi = grid.min(0) - 1e-4, grid.max(0) + 1e-4
    t = np.asarray(arrays["task"][:, :need], np.float64)
    t = t.reshape(*t.shape[:2], -1)
    if t.size and (t.shape[2] != grid.shape[1] or ((t < lo) | (t > hi)).any()):
        raise ResultsError(
            f"{path}: task holds parameters outside the task's grid [{lo.min():g}, "
            f"{hi.max():g}]: the file was damaged or edited"
        )
    S = StudySpec.from_json(meta["spec"]).n_seeds
    _check_db(path, arrays, S, grid.shape[1], (lo, hi))


def _check_db(path: Path, arrays: dict, S: int, tau_dim: int, bounds) -> None:
    """Refuses CSM databases of the wrong shape, with non-finite entries or
    task parameters outside the grid's ``bounds`` (lo, hi)."""
    db = [k for k in (*DB_KEYS.values(), "db_mask") if k in arrays]
    if not db:
        return
    if len(db) != len(DB_KEYS) + 1:
        raise ResultsError(f"{path} holds only some of the CSM database: {db}")
    valid = arrays["db_valid"]
    shapes_ok = (
        valid.dtype == bool
        and valid.ndim == 2
        and valid.shape[0] == S
        and all(arrays[k].shape[:2] == valid.shape for k in db)
        and arrays["db_taus"].ndim == 3
        and arrays["db_taus"].shape[2] == tau_dim
        and arrays["db_thetas"].ndim == 3
        and all(arrays[k].dtype.kind in "fiub" for k in db)
    )
    if not shapes_ok:
        raise ResultsError(
            f"{path}: the CSM database (db_*) has shapes "
            f"{[arrays[k].shape for k in db]}; expected ({S} seeds, capacity, ...): "
            "the file was damaged or edited"
        )
    for k in ("db_taus", "db_thetas"):
        if not np.isfinite(arrays[k][valid]).all():
            raise ResultsError(
                f"{path}: {k} holds NaN or inf in a valid entry; a study's CSM "
                "database is finite: the file was damaged or edited"
            )
    lo, hi = bounds
    taus = arrays["db_taus"][valid]
    if ((taus < lo) | (taus > hi)).any():
        raise ResultsError(
            f"{path}: db_taus holds parameters outside the task's grid: the file "
            "was damaged or edited"
        )
