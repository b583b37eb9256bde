"""``checkpoint.npz``: the carried learner state after the last finished chunk.

Entries are named by their path in the learner state ("state.power.theta"),
so a checkpoint says what it holds and a reordered or renamed field is refused
by name. A checkpoint holds the leaves its learner carries
(``learners.state.carried``); one that holds more (written before a field
became a learner's own, or by a joint study before its learners' folders kept
only theirs) resumes without them. Checkpoints written before named leaves
held them in flattening order as "leaf_0000", ...; they are still read, by
the layout of the state then. Besides the state a checkpoint holds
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
# Leaves older checkpoints hold that a learner no longer carries
# (``learners.state.carried``): every learner's state held da Silva's
# observations, the CSM's latest rewards of both kinds, the count of finished
# blocks and a joint learner's config index; a joint study wrote its refit
# into every learner's folder. Where this study's state lacks them they are
# not read; any other leaf this study's state lacks is refused.
_DROPPED_LEAVES = frozenset(
    f"{_STATE}.{n}"
    for n in (
        "n_blocks",
        "r_exp",
        "r_lin",
        "obs_x",
        "obs_y",
        "obs_mask",
        "learner_idx",
        "refit.start",
        "refit.before",
        "refit.after",
        "refit.mask",
    )
)
# The learner state's fields in flattening order when checkpoints held
# positional leaves (version 0.1.0); ``power``, ``db`` and ``lr`` have the
# structure they have now. Fields added since followed them.
_POSITIONAL_FIELDS = (
    "key",
    "update",
    "block_end",
    "task_idx",
    "n_blocks",
    "power",
    "db",
    "lr",
    "init_rewards",
    "r_exp",
    "r_lin",
    "eisp",
    "obs_x",
    "obs_y",
    "obs_mask",
    "rollouts",
    "next_thetas",
    "next_reward",
    "learner_idx",
)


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
        layout = _positional_layout(names)
        keys = [f"{_OLD_LEAF}{i:04d}" for i in range(len(layout))]
        extra = sorted(k for k in arrays if k.startswith(_OLD_LEAF) and k not in keys)
        arrays = {
            n: arrays[k] for n, k in zip(layout, keys, strict=True) if k in arrays
        }
    else:
        extra = sorted(
            k
            for k in arrays
            if k.startswith(_STATE) and k not in names and k not in _DROPPED_LEAVES
        )
    arrays = _added_leaves(arrays, names, leaves)
    missing = [n for n in names if n not in arrays]
    if missing or extra:
        what = f"lacks {', '.join(missing)}" if missing else ""
        what += " and " if missing and extra else ""
        what += f"holds unknown {', '.join(extra)}" if extra else ""
        raise ResultsError(
            f"checkpoint does not match this study's learner state: it {what}"
        )
    loaded = [arrays[n] for n in names]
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


def _positional_layout(names: list[str]) -> list[str]:
    """The leaf names of a positional checkpoint, ``leaf_0000``'s first: the
    fields of ``_POSITIONAL_FIELDS`` (a field ``names`` lacks as its one leaf,
    which is then not read), then the later fields of ``names``."""
    layout = []
    for field in _POSITIONAL_FIELDS:
        top = f"{_STATE}.{field}"
        layout += [n for n in names if n == top or n.startswith(top + ".")] or [top]
    return layout + [n for n in names if n not in layout]


def _added_leaves(arrays: dict, names: list, leaves: list) -> dict:
    """``arrays`` with the ``_ADDED_LEAVES`` an older checkpoint lacks, as zeros."""
    out = dict(arrays)
    for n, t in zip(names, leaves, strict=True):
        if n in _ADDED_LEAVES and n not in out:
            out[n] = np.zeros(t.shape, t.dtype)
    return out


def _db_thetas(state) -> np.ndarray:
    """The policies of the CSM database entries in use (valid ones)."""
    db = state.db
    return np.asarray(db.thetas)[np.asarray(db.valid).astype(bool)]
