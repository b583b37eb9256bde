"""``checkpoint.npz``: the carried learner state after the last finished chunk.

Entries are named by their path in the learner state ("state.power.theta"),
so a checkpoint says what it holds and a reordered or renamed field is refused
by name. Checkpoints written before held the leaves in flattening order as
"leaf_0000", ...; they are still read that way. Besides the state it holds
``updates_done`` and the study's ``fingerprint``.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax.io import UnsafeFileError, read_npz
from aicsm_jax.results.exceptions import ResultsError

_STATE = "state"
_OLD_LEAF = "leaf_"
# Leaves the learner state gained after checkpoints were first written; an
# older checkpoint gets the value they had in effect then: no rollout carried
# into the next update was flagged diverged (its flags were not kept).
_ADDED_LEAVES = ("state.next_diverged",)


def leaf_names(tree) -> list[str]:
    """``"state" + keystr(path)`` of every leaf, in flattening order."""
    paths = jax.tree_util.tree_flatten_with_path(tree)[0]
    return [_STATE + jax.tree_util.keystr(path) for path, _ in paths]


def checkpoint_arrays(state, done: int, fp: str) -> dict:
    """The members of the checkpoint of ``state`` after ``done`` updates."""
    leaves = jax.tree.leaves(state)
    arrays = {n: np.asarray(x) for n, x in zip(leaf_names(state), leaves, strict=True)}
    return {**arrays, "updates_done": np.int64(done), "fingerprint": np.str_(fp)}


def read_checkpoint(
    path: Path, fps: tuple, n_total: int, template: Callable
) -> tuple[int, object]:
    """The updates done and the learner state of a checkpoint.

    Args:
      path: the ``checkpoint.npz``.
      fps: the fingerprints it may carry (the study's).
      n_total: the study's budget of updates.
      template: returns the shape of the state (``jax.eval_shape`` of init).
    """
    try:
        arrays = read_npz(path, _member)
        done = arrays.pop("updates_done")
        ck_fp = arrays.pop("fingerprint", None)
    except UnsafeFileError as e:
        raise ResultsError(str(e)) from None
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, EOFError) as e:
        raise ResultsError(f"{path} is unreadable: {e}") from e
    ck_fp = None if ck_fp is None else str(ck_fp)
    if ck_fp not in fps:
        raise ResultsError(
            f"{path} is from another study (fingerprint "
            f"{ck_fp}, this study {fps[0]}); it cannot be resumed from"
        )
    if done.shape != () or done.dtype.kind not in "iu" or not 0 <= int(done) <= n_total:
        raise ResultsError(
            f"{path} records {done.tolist()!r} updates done; expected an "
            f"integer in [0, {n_total}]: it was damaged or edited"
        )
    try:
        return int(done), state_from_arrays(template(), arrays)
    except KeyError as e:
        raise ResultsError(f"{path} is unreadable: {e}") from e


def _member(name: str) -> bool:
    return name.startswith((_STATE, _OLD_LEAF)) or name in (
        "updates_done",
        "fingerprint",
    )


def state_from_arrays(template, arrays: dict):
    """The state of ``template``'s structure from a checkpoint's arrays (named
    leaves, or the positional ``leaf_NNNN`` of older checkpoints)."""
    leaves, treedef = jax.tree.flatten(template)
    names = leaf_names(template)
    if any(k.startswith(_OLD_LEAF) for k in arrays):
        stored = [f"{_OLD_LEAF}{i:04d}" for i in range(len(leaves))]
        extra = sorted(k for k in arrays if k.startswith(_OLD_LEAF))[len(leaves) :]
    else:
        stored = names
        extra = sorted(k for k in arrays if k.startswith(_STATE) and k not in names)
    arrays = _added_leaves(arrays, names, stored, leaves)
    missing = [n for n, k in zip(names, stored, strict=True) if k not in arrays]
    if missing or extra:
        what = f"lacks {', '.join(missing)}" if missing else ""
        what += " and " if missing and extra else ""
        what += f"holds unknown {', '.join(extra)}" if extra else ""
        raise ResultsError(
            f"checkpoint does not match this study's learner state: it {what}"
        )
    loaded = [arrays[k] for k in stored]
    for n, a, t in zip(names, loaded, leaves, strict=True):
        if a.shape != t.shape or a.dtype != t.dtype:
            raise ResultsError(
                f"checkpoint does not match this study: {n} is {a.dtype} "
                f"{a.shape}, expected {t.dtype} {t.shape}"
            )
    state = jax.tree.unflatten(treedef, [jnp.asarray(a) for a in loaded])
    # NaN or inf are legitimate in some leaves (no fit yet), never in a policy.
    for what, x in (("policy", state.power.theta), ("CSM database", _db_thetas(state))):
        if not np.all(np.isfinite(np.asarray(x))):
            raise ResultsError(
                f"checkpoint holds a non-finite {what} ({np.asarray(x).ravel()[0]} "
                "...): it was damaged or edited; it cannot be resumed from"
            )
    return state


def _added_leaves(arrays: dict, names: list, stored: list, leaves: list) -> dict:
    """``arrays`` with the ``_ADDED_LEAVES`` an older checkpoint lacks, as zeros."""
    out = dict(arrays)
    for n, k, t in zip(names, stored, leaves, strict=True):
        if n in _ADDED_LEAVES and k not in out:
            out[k] = np.zeros(t.shape, t.dtype)
    return out


def _db_thetas(state) -> np.ndarray:
    """The policies of the CSM database entries in use (valid ones)."""
    db = state.db
    return np.asarray(db.thetas)[np.asarray(db.valid).astype(bool)]
