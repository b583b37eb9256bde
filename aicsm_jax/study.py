"""Many seeds of a learner at once, over all local devices, with results on disk.

A study runs ``n_seeds`` independent runs of one learner as one program: seeds
are sharded over the local devices (``jax.sharding``; one process) and, on each
device, batched by the batching switch (``vmap`` on a GPU, ``lax.map`` on the
CPU). The budget of policy updates is cut into chunks; after each chunk the
carried state and the histories so far are written atomically, so an
interrupted study resumes (``resume=True``) without repeating or losing a
finished chunk.

Files in the output folder:
- ``config.json``: the study spec, its fingerprint, the seeds, package
  versions, device, progress.
- ``checkpoint.npz``: the carried learner state after the last finished chunk,
  one array per leaf named by its path in the state (``state.power.theta``).
- ``results.npz``: the histories (seeds, updates, ...) of the finished chunks
  and each seed's CSM database after the last of them (``db_*``).
- ``.aicsm_jax.lock``: the lock a running study holds on the folder.

``results.npz`` and ``checkpoint.npz`` carry the fingerprint of the study that
wrote them (a hash of its spec); loading and resuming check it against
``config.json``, so files of another study are refused, not mixed in.

A joint study (``StudySpec.learners``, e.g. active and random) runs several
learners as one program over (learner, seed) pairs, so they share every
sequential physics call; each learner's folder ``OUT/<name>`` holds exactly the
files above, as its separate study would write them (``config.json`` also
lists the learners it ran with under ``joint``).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from aicsm_jax import analysis, batching, csm
from aicsm_jax.io import (
    FolderBusyError,
    FolderLock,
    UnsafeFileError,
    read_json,
    remove_stale_tmp,
)
from aicsm_jax.io import read_npz as _read_npz
from aicsm_jax.io import write_json as _write_json
from aicsm_jax.io import write_npz as _write_npz
from aicsm_jax.learners import History, Learner
from aicsm_jax.machine import (
    available_bytes,
    check_compiled_memory,
    check_rollout,
    device_info,
    estimate_bytes,
    gb,
    peak_device_bytes,
    versions,
)
from aicsm_jax.progress import StudyProgress, update_metrics
from aicsm_jax.spec import (
    DB_KEYS,
    FORMAT_VERSION,
    StudySpec,
    canonical,
    fingerprint,
    fingerprints_of,
)
from aicsm_jax.tasks import TASK_NAMES, load_task, protocol

# The files of a study folder (the temporary files of their writes are the only
# ones start-up cleans).
STUDY_FILES = ("config.json", "checkpoint.npz", "results.npz")
# A config.json larger than this is no study's (a million seeds' keys are 30 MB).
MAX_CONFIG_BYTES = 64 * 2**20


class ResultsError(RuntimeError):
    """A results folder that is missing, truncated, from another version or
    another study, or that cannot be resumed as asked."""


class StudyBusyError(ResultsError, FolderBusyError):
    """Another study holds the output folder."""


class DivergenceError(RuntimeError):
    """More than ``analysis.MAX_DIVERGED_SHARE`` of one update's rollouts
    diverged, and the study was not told to go on (``allow_divergence``)."""


# -- running ---------------------------------------------------------------------
def seed_keys(seed: int, n_seeds: int) -> jax.Array:
    """(n_seeds, 2) keys; key i does not depend on n_seeds."""
    base = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n_seeds))


class _Runner:
    """Jitted, seed-batched, device-sharded ``init`` and ``advance``."""

    def __init__(self, learner: Learner, n_seeds: int, batch_mode: str, devices=None):
        self.learner = learner
        self.devices = list(devices if devices is not None else jax.local_devices())
        self.n_dev = len(self.devices)
        # Pad the seeds to a multiple of the device count; padded seeds are cut.
        self.n_seeds = n_seeds
        self.n_padded = -(-n_seeds // self.n_dev) * self.n_dev
        self.mode = batching.resolve(batch_mode)
        self.mesh = Mesh(np.array(self.devices), ("seeds",))
        # Seeds whose temporaries are alive at once (lax.map: one per device).
        self.concurrent = self.n_padded if self.mode == "vmap" else self.n_dev
        self._advance = {}
        # Whether ``advance`` compiles ahead and refuses a program that needs more
        # memory than the devices have (``machine.check_compiled_memory``).
        self.check_memory = False

        def local_init(keys_idx):
            # keys (B, 2) and each run's config index (B,) of a joint learner
            return batching.batch_map(lambda a: learner.init(*a), keys_idx, self.mode)

        self._init = jax.jit(self._sharded(local_init))

    def _sharded(self, fn, n_replicated: int = 0):
        """fn(seed-batched tree, *replicated scalars), sharded over the seeds."""
        if self.n_dev == 1:
            return fn
        return jax.shard_map(
            fn,
            mesh=self.mesh,
            in_specs=(P("seeds"), *([P()] * n_replicated)),
            out_specs=P("seeds"),
            check_vma=False,
        )

    def pad(self, tree):
        """Rows padded to ``n_padded`` with copies of the last (the same run)."""
        if self.n_padded == self.n_seeds:
            return tree

        def one(x):
            extra = jnp.broadcast_to(
                x[-1:], (self.n_padded - self.n_seeds, *x.shape[1:])
            )
            return jnp.concatenate([x, extra])

        return jax.tree.map(one, tree)

    def put(self, tree):
        if self.n_dev == 1:
            return tree
        sharding = NamedSharding(self.mesh, P("seeds"))
        return jax.device_put(tree, sharding)

    def init(self, keys: jax.Array, learner_idx: jax.Array | None = None):
        """States of the runs of ``keys`` (with ``learner_idx``: of those configs)."""
        if learner_idx is None:
            learner_idx = jnp.zeros(keys.shape[0], jnp.int32)
        return self._init(self.put(self.pad((keys, jnp.asarray(learner_idx)))))

    def advance(self, state, n: int, done: int):
        """Runs n updates of every seed; ``done`` is the updates state has done.

        ``done`` is a traced argument, so every chunk of n updates shares one
        program, and it is the same for all seeds, so the learner runs its
        block-start fits under a real ``lax.cond``.
        """
        # The schedule follows ``done``: it must be the state's own count.
        have = np.asarray(jax.device_get(state.update)).reshape(-1)
        if have.size and not np.all(have == done):
            raise ResultsError(
                f"the learner state has done {sorted(set(have.tolist()))} updates, "
                f"not {done}: the checkpoint does not match the results"
            )
        if n not in self._advance:

            def local(st, u0):
                return batching.batch_map(
                    lambda s: self.learner.advance(s, n, u0), st, self.mode
                )

            prog = jax.jit(self._sharded(local, n_replicated=1))
            if self.check_memory:
                # The compiled program's own needs, not an estimate: it is compiled
                # here anyway, and the compiled executable is the one that runs.
                prog = prog.lower(self.put(state), jnp.int32(done)).compile()
                try:
                    check_compiled_memory(prog, f"a chunk of {n} updates")
                except MemoryError as e:
                    raise ResultsError(str(e)) from None
            self._advance[n] = prog
        return self._advance[n](self.put(state), jnp.int32(done))


# Checkpoint entries are named by their path in the learner state
# ("state.power.theta"), so a checkpoint says what it holds and a reordered or
# renamed field is refused by name. Checkpoints written before held the leaves
# in flattening order as "leaf_0000", ...; they are still read that way.
_STATE = "state"
_OLD_LEAF = "leaf_"


def _leaf_names(tree) -> list[str]:
    """``"state" + keystr(path)`` of every leaf, in flattening order."""
    paths = jax.tree_util.tree_flatten_with_path(tree)[0]
    return [_STATE + jax.tree_util.keystr(path) for path, _ in paths]


def _tree_to_arrays(tree) -> dict:
    leaves = jax.tree.leaves(tree)
    return {n: np.asarray(x) for n, x in zip(_leaf_names(tree), leaves)}


def _arrays_to_tree(template, arrays: dict):
    """The state of ``template``'s structure from a checkpoint's arrays (named
    leaves, or the positional ``leaf_NNNN`` of older checkpoints)."""
    leaves, treedef = jax.tree.flatten(template)
    names = _leaf_names(template)
    if any(k.startswith(_OLD_LEAF) for k in arrays):
        stored = [f"{_OLD_LEAF}{i:04d}" for i in range(len(leaves))]
        extra = sorted(k for k in arrays if k.startswith(_OLD_LEAF))[len(leaves) :]
    else:
        stored = names
        extra = sorted(k for k in arrays if k.startswith(_STATE) and k not in names)
    arrays = _added_leaves(arrays, names, stored, leaves)
    missing = [n for n, k in zip(names, stored) if k not in arrays]
    if missing or extra:
        what = f"lacks {', '.join(missing)}" if missing else ""
        what += " and " if missing and extra else ""
        what += f"holds unknown {', '.join(extra)}" if extra else ""
        raise ResultsError(
            f"checkpoint does not match this study's learner state: it {what}"
        )
    loaded = [arrays[k] for k in stored]
    for n, a, t in zip(names, loaded, leaves):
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


# Leaves the learner state gained after checkpoints were first written; an
# older checkpoint gets the value they had in effect then: no rollout carried
# into the next update was flagged diverged (its flags were not kept).
_ADDED_LEAVES = ("state.next_diverged",)


def _added_leaves(arrays: dict, names: list, stored: list, leaves: list) -> dict:
    """``arrays`` with the ``_ADDED_LEAVES`` an older checkpoint lacks, as zeros."""
    out = dict(arrays)
    for n, k, t in zip(names, stored, leaves):
        if n in _ADDED_LEAVES and k not in out:
            out[k] = np.zeros(t.shape, t.dtype)
    return out


def _db_thetas(state) -> np.ndarray:
    """The policies of the CSM database entries in use (valid ones)."""
    db = state.db
    return np.asarray(db.thetas)[np.asarray(db.valid).astype(bool)]


def _check_folder_arg(out_dir, fn: str, none: bool = False) -> None:
    ok = isinstance(out_dir, str | os.PathLike) or (none and out_dir is None)
    if not ok or (out_dir is not None and not str(os.fspath(out_dir)).strip()):
        raise TypeError(
            f"{fn}: out_dir must name a folder (str or os.PathLike"
            f"{' or None' if none else ''}), got {out_dir!r:.60}"
        )


def _check_call(spec, out_dir, **flags) -> None:
    """run_study's arguments, by type (one line naming the argument)."""
    if not isinstance(spec, StudySpec):
        raise TypeError(
            f"run_study: spec must be a StudySpec, got {type(spec).__name__}"
            + (
                " (StudySpec.from_json(d) reads a spec's JSON)"
                if isinstance(spec, dict)
                else ""
            )
        )
    _check_folder_arg(out_dir, "run_study", none=True)
    for k, v in flags.items():
        if not isinstance(v, bool | np.bool_):
            raise TypeError(f"run_study: {k} must be True or False, got {v!r:.60}")
    if jax.config.jax_enable_x64:
        raise ValueError(
            "run_study: jax_enable_x64 is on; aicsm_jax runs in float32 (its "
            "studies and fingerprints assume it): switch it off (unset "
            "JAX_ENABLE_X64)"
        )


def run_study(
    spec: StudySpec,
    out_dir: str | os.PathLike | None = None,
    resume: bool = False,
    progress: Callable[[str], None] | str | None = "bar",
    devices=None,
    *,
    callback: Callable[[int, dict], None] | None = None,
    force: bool = False,
    check_memory: bool = True,
    allow_divergence: bool | None = None,
) -> dict:
    """Runs a study; returns the histories as numpy arrays (seeds first).

    A joint study (``spec.learners``) runs its learners as one program over
    (learner, seed) pairs and writes each learner's results into
    ``out_dir/<name>`` (``spec.parts()``) as that learner's separate study
    would: ``load_results``, export, plots, the report, and resuming a folder on
    its own read it as one. Each learner's runs are its separate study's runs
    (the same keys and config) in another XLA program, so they agree up to
    that program's rounding (exactly on the toy task, tests/test_study.py).
    Resuming resumes every folder; where an
    interruption left them at different updates, each resumes as a separate
    study. It returns ``{name: histories}``.

    Args:
      spec: what to run. Its ``task`` is a built-in name, a
        ``"package.module:factory"`` or any object meeting the task protocol
        (``aicsm_jax.tasks.protocol``), checked before anything is built.
      out_dir: folder for config, checkpoint and results (None: nothing written).
        It is locked for the life of the study: a second study on it fails.
      resume: continue the study in ``out_dir`` from its last finished chunk.
      progress: ``"bar"``: a progress bar with an ETA on stderr, after a
        "compiling" notice; a function: called with one line per finished chunk
        (e.g. ``print``); None: silent (``aicsm_jax.progress``).
      devices: devices to shard seeds over (default: all local devices).
      callback: ``callback(update, metrics)`` for every policy update (1-based),
        once its chunk has finished; ``metrics`` is a dict of per-seed means
        (``aicsm_jax.progress.update_metrics``), in a joint study a dict of
        them per learner folder name.
      force: start from update 0 where ``resume`` finds no checkpoint to resume
        from, or where ``out_dir`` holds results without a ``config.json``
        (they are overwritten).
      check_memory: refuse, before anything runs, a study whose estimated
        memory (``estimate_bytes``) exceeds what the devices have.
      allow_divergence: go on where more than
        ``analysis.MAX_DIVERGED_SHARE`` of one update's rollouts diverged
        (None: as ``allowing_divergence`` says, else False). Either way the
        first update with a diverged rollout is warned of on stderr (one line)
        and the histories count them (``diverged_power``, ``diverged_eval``).

    Raises:
      ValueError: settings that cannot run (seed outside [0, 2**32), a joint
        study whose configs differ outside ``learners.JOINT_FIELDS``, ...).
      TaskError: a task that cannot be loaded or does not meet the protocol
        (``protocol.TaskTypeError`` is a TypeError, ``TaskValueError`` a
        ValueError), with the attribute and what was expected.
      DivergenceError: more than ``analysis.MAX_DIVERGED_SHARE`` of one
        update's rollouts diverged (the finished chunks, that one's too, are
        written first), unless ``allow_divergence``.
      ResultsError: resuming a folder whose config differs or whose files are
        unreadable, from another study, or missing (unless ``force``); a study
        too large for memory; ``StudyBusyError`` if another study holds the
        folder.
      FileExistsError: ``out_dir`` holds a study and ``resume`` is False.
      OSError: ``out_dir`` cannot be created or written (found before the
        study is built).
    """
    _check_call(spec, out_dir, resume=resume, force=force)
    spec.check()
    out = Path(out_dir) if out_dir is not None else None
    # A single study is named by its folder where it has one (an ablation
    # variant's folder says which variant), a joint one by its learners' folders.
    parts = list(spec.parts())
    if spec.learners:
        names = parts
    else:
        names = [(out.name if out is not None else "") or spec.learner.learner]
    label = f"{spec.task_name}/{'+'.join(names)}"
    report = StudyProgress(progress, spec.learner.n_updates, label)
    folders = [] if out is None else [out / n for n in parts]
    args = (out, resume, report, devices, callback, force, check_memory)
    allow = _ALLOW_DIVERGENCE.set(
        _ALLOW_DIVERGENCE.get() if allow_divergence is None else allow_divergence
    )
    try:
        with contextlib.ExitStack() as locks:
            if not spec.learners:
                if out is not None:
                    locks.enter_context(FolderLock(out))
                return _run_locked(spec, *args)
            for f in folders:
                locks.enter_context(FolderLock(f))
            return _run_joint(spec, *args)
    except FolderBusyError as e:
        raise StudyBusyError(str(e)) from None
    finally:
        _ALLOW_DIVERGENCE.reset(allow)
        report.close()


# Whether a study goes on past the divergence limit where its caller does not
# say (``allowing_divergence``: the experiments' ``--allow-divergence``).
_ALLOW_DIVERGENCE = contextvars.ContextVar("allow_divergence", default=False)


@contextlib.contextmanager
def allowing_divergence(allow: bool = True):
    """Within the block, ``run_study`` calls that do not say otherwise go on
    past the divergence limit (``allow_divergence``)."""
    token = _ALLOW_DIVERGENCE.set(bool(allow))
    try:
        yield
    finally:
        _ALLOW_DIVERGENCE.reset(token)


def _check_folder(out: Path | None, resume: bool, force: bool, report) -> None:
    """Refuses, before anything is built, a folder this study may not write."""
    if out is None:
        return
    removed = remove_stale_tmp(out, STUDY_FILES)
    if removed:
        report.note(
            f"removed {len(removed)} temporary file(s) an interrupted write left "
            f"in {out}"
        )
    has_config = (out / "config.json").exists()
    leftovers = [n for n in ("checkpoint.npz", "results.npz") if (out / n).exists()]
    if has_config and not resume:
        raise FileExistsError(
            f"{out} already holds a study; pass resume=True (--resume) to "
            "continue it or choose another folder"
        )
    if not has_config and not force and (resume or leftovers):
        held = " and ".join(leftovers)
        if not resume:
            raise ResultsError(
                f"{out} holds {held} but no config.json; pass force=True "
                "(--force) to start a new study there, overwriting them, or "
                "choose another folder"
            )
        raise ResultsError(
            f"cannot resume {out}: its config.json is missing"
            + (
                f" but it holds {held}; pass"
                if leftovers
                else "; start a new study without resume (--resume), or pass"
            )
            + " force=True (--force) to start from update 0"
        )


@dataclass
class _Study:
    """One study's folder: its meta, finished chunks and resumed state."""

    spec: StudySpec
    out: Path | None
    meta: dict
    chunks: list = field(default_factory=list)
    done: int = 0
    state: object = None  # the resumed learner state (None: start afresh)
    wall0: float = 0.0

    def write(self, learner: Learner, state, done: int, seconds: float) -> None:
        """Writes the results, checkpoint and config after ``done`` updates."""
        meta, fp = self.meta, self.meta["fingerprint"]
        meta["updates_done"] = done
        meta["complete"] = done >= self.spec.learner.n_updates
        meta["wall_time_s"] = self.wall0 + seconds
        meta["peak_device_bytes"] = peak_device_bytes()
        # Results first, then the checkpoint, then the config: an interruption
        # between them leaves results ahead of the checkpoint (resume cuts them
        # back) or the config behind both (resume rewrites it).
        _write_npz(
            self.out / "results.npz",
            {
                **_results_arrays(self.chunks, meta),
                **_db_arrays(learner, state, self.spec.n_seeds),
            },
        )
        _write_npz(
            self.out / "checkpoint.npz",
            {
                **_tree_to_arrays(state),
                "updates_done": np.int64(done),
                "fingerprint": np.str_(fp),
            },
        )
        _write_json(self.out / "config.json", meta)

    def level_config(self, learner: Learner, state, seconds: float) -> None:
        """A fresh study writes its config; a resumed one whose config is behind
        its checkpoint (killed between the two) brings the config level."""
        if self.out is None:
            return
        if self.state is None:
            _write_json(self.out / "config.json", self.meta)
        elif load_config(self.out)["updates_done"] != self.done:
            self.write(learner, state, self.done, seconds)


def _checkpoint_member(name: str) -> bool:
    return name.startswith((_STATE, _OLD_LEAF)) or name in (
        "updates_done",
        "fingerprint",
    )


# The members of results.npz (_results_arrays, _db_arrays); nothing else is read.
RESULTS_MEMBERS = frozenset(
    (*History._fields, "format_version", "fingerprint", "tau_values", "meta_json")
    + (*DB_KEYS.values(), "db_mask")
)


def _open(spec, out, resume, force, report, task, template) -> _Study:
    """The meta of a study and, when resuming, its chunks and state."""
    fp = fingerprint(spec)
    keys = seed_keys(spec.seed, spec.n_seeds)
    meta = {
        "format_version": FORMAT_VERSION,
        "fingerprint": fp,
        "spec": spec.to_json(),
        "seeds": {
            "base_seed": spec.seed,
            "n_seeds": spec.n_seeds,
            "keys": np.asarray(keys).tolist(),
        },
        "versions": versions(),
        "device": device_info(),
        "tau_values": np.asarray(task.tau_values).tolist(),
        "task_units": str(getattr(task, "units", "")),  # for labels, never code
        "updates_done": 0,
        "complete": False,
        "wall_time_s": 0.0,
    }
    st = _Study(spec, out, meta)
    if out is None or not resume or not (out / "config.json").exists():
        return st
    old = load_config(out)
    if canonical(old["spec"]) != canonical(spec.to_json()):
        diff = spec_diff(old["spec"], spec.to_json())
        raise ResultsError(
            f"{out} holds a different study (its {diff}); resume it with the "
            "same settings or choose another folder"
        )
    if "fingerprint" not in old:
        if not force:
            raise ResultsError(no_fingerprint(out, resume=True))
        # Adopted: the config takes this spec's fingerprint; the checkpoint and
        # results must still carry it (or none), checked below as always.
        report.note(f"adopting {out}/config.json, which had no fingerprint")
        old["fingerprint"] = fp
    if old["fingerprint"] not in fingerprints_of(old["spec"]):
        raise ResultsError(
            f"{out}/config.json has fingerprint {old['fingerprint']} but its spec "
            f"gives {fp}: the file was edited by hand"
        )
    if old["fingerprint"] != fp:
        # Written while an ADDED_FIELDS entry was hashed: the same study, kept
        # under the spec and fingerprint it was written with.
        meta["spec"], meta["fingerprint"] = old["spec"], old["fingerprint"]
        fp = old["fingerprint"]
    st.wall0 = meta["wall_time_s"] = _number(old.get("wall_time_s", 0.0), 0.0)
    n_total = spec.learner.n_updates
    if (out / "checkpoint.npz").exists():
        try:
            arrays = _read_npz(out / "checkpoint.npz", _checkpoint_member)
            done = arrays.pop("updates_done")
            ck_fp = arrays.pop("fingerprint", None)
        except UnsafeFileError as e:
            raise ResultsError(str(e)) from None
        except (OSError, zipfile.BadZipFile, KeyError, ValueError, EOFError) as e:
            raise ResultsError(f"{out}/checkpoint.npz is unreadable: {e}") from e
        ck_fp = None if ck_fp is None else str(ck_fp)
        if ck_fp not in (fp, old["fingerprint"]):
            raise ResultsError(
                f"{out}/checkpoint.npz is from another study (fingerprint "
                f"{ck_fp}, this study {fp}); it cannot be resumed from"
            )
        if (
            done.shape != ()
            or done.dtype.kind not in "iu"
            or not 0 <= int(done) <= n_total
        ):
            raise ResultsError(
                f"{out}/checkpoint.npz records {done.tolist()!r} updates done; expected an "
                f"integer in [0, {n_total}]: it was damaged or edited"
            )
        st.done = int(done)
        try:
            st.state = _arrays_to_tree(template(), arrays)
        except KeyError as e:
            raise ResultsError(f"{out}/checkpoint.npz is unreadable: {e}") from e
        res = load_results(out, allow_incomplete=True, _min_updates=st.done, _meta=old)
        st.chunks.append({k: res[k][:, : st.done] for k in History._fields})
        report.note(f"resuming {out}: {st.done}/{n_total} policy updates already done")
    elif old["updates_done"] > 0 and not force:
        raise ResultsError(
            f"cannot resume {out}: its checkpoint.npz is missing but config.json "
            f"says {old['updates_done']} updates are done; pass force=True "
            "(--force) to start again from update 0"
        )
    return st


def _load_task(spec: StudySpec):
    """The spec's task; a user task (not built-in) is also run once on its
    demonstration, so one that returns NaN or rewards out of range fails now."""
    task = load_task(spec.task, **spec.task_kwargs)
    check_rollout(task, spec.learner.n_rollouts)
    if not (isinstance(spec.task, str) and spec.task in TASK_NAMES):
        protocol.probe(task)
    return task


def _check_chunk(task, hist, done: int) -> None:  # done: before the chunk
    """Fails the study, before the chunk is saved, where the task's rewards of
    the CSM are not finite or out of their range (``protocol.REWARD_RANGES``)."""
    for f, (lo, hi) in protocol.REWARD_RANGES.items():
        v = np.asarray(getattr(hist, f))  # (seeds, n, K)
        bad = ~np.isfinite(v) | (v < lo - 1e-6) | (v > hi + 1e-6)
        if bad.any():
            s, j, k = (int(x[0]) for x in np.nonzero(bad))
            tau = np.asarray(task.tau_values)[k]
            raise protocol.TaskValueError(
                f"{protocol.task_label(task)!r} returned {f} {float(v[s, j, k])} at tau "
                f"{tau} (seed {s}, update {done + j + 1}); a task's "
                f"{f} must be finite and in [{lo:g}, {hi:g}]: the study stops "
                "(its finished chunks are kept)"
            )


def _check_divergence(spec, task, hists: dict, done: int, warned: set, report):
    """Warns (one line on stderr) at the first update of each study in
    ``hists`` ({folder name: chunk History}) with diverged rollouts; raises
    DivergenceError where one update's share exceeds the limit, unless allowed.

    ``done``: updates before the chunk.
    """
    allow = _ALLOW_DIVERGENCE.get()
    n_roll = spec.learner.n_rollouts
    for name, hist in hists.items():
        d = analysis.diverged_per_update(
            hist.diverged_power, hist.diverged_eval, n_roll
        )
        for j in np.flatnonzero(d["power"] + d["evaluation"]):
            what = _diverged_line(spec, task, name, d, j, done)
            if name not in warned:
                warned.add(name)
                _warn(
                    report,
                    f"warning: {what}; a diverged rollout (NaN or exploding "
                    "physics) is scored as the worst result, so the study "
                    "learns as if those policies had failed",
                )
            share = float(d["share"][j])
            if share > analysis.MAX_DIVERGED_SHARE and not allow:
                raise DivergenceError(
                    f"{what}: {100 * share:.3g}% of the update's rollouts, more "
                    f"than the {100 * analysis.MAX_DIVERGED_SHARE:g}% a study "
                    'allows (docs/design.md, "Diverged rollouts"); the study '
                    "stops (its finished chunks are kept); resume it with "
                    "--resume --allow-divergence (allow_divergence=True) to go on"
                )


def _diverged_line(spec, task, name: str, d: dict, j: int, done: int) -> str:
    """``[task/name] n of m rollouts diverged at update u (...) at tau ...``."""
    taus = np.asarray(task.tau_values)
    per = d["per_tau"][j]
    at = ", ".join(
        f"{_tau_text(taus[k])} ({int(per[k])})" for k in np.flatnonzero(per)[:6]
    )
    more = f" and {np.count_nonzero(per) - 6} more" if np.count_nonzero(per) > 6 else ""
    units = getattr(task, "units", "")
    return (
        f"[{spec.task_name}/{name}] {int(d['power'][j] + d['evaluation'][j])} of "
        f"{d['rollouts']} rollouts diverged at update {done + j + 1} (PoWER "
        f"{int(d['power'][j])}, evaluation {int(d['evaluation'][j])}) at task "
        f"parameter {at}{more}{' ' + units if units else ''}"
    )


def _tau_text(tau) -> str:
    t = np.atleast_1d(np.asarray(tau, float))
    return f"{t[0]:g}" if t.size == 1 else "(" + ", ".join(f"{v:g}" for v in t) + ")"


def _warn(report, text: str) -> None:
    """A warning on stderr, above the progress bar where there is one; also
    with ``progress=None``: a divergence is never silent."""
    if report.mode == "bar":
        report.note(text)
    else:
        print(text, file=sys.stderr, flush=True)


def _histories(chunks: list[dict]) -> dict:
    return {k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields}


def _run_locked(spec, out, resume, report, devices, callback, force, check_memory):
    _check_folder(out, resume, force, report)
    task = _load_task(spec)
    learner = Learner(task, spec.learner)
    runner = _Runner(learner, spec.n_seeds, spec.batch_mode, devices)
    runner.check_memory = check_memory
    if check_memory:
        _check_memory(learner, spec, runner)
    keys = seed_keys(spec.seed, spec.n_seeds)
    st = _open(
        spec,
        out,
        resume,
        force,
        report,
        task,
        lambda: jax.eval_shape(runner.init, keys),
    )
    n_total, done = spec.learner.n_updates, st.done
    t_start = time.perf_counter()
    report.start(done)
    state = runner.init(keys) if st.state is None else st.state
    st.level_config(learner, state, 0.0)
    warned = set()
    name = out.name if out is not None and out.name else spec.learner.learner
    while done < n_total:
        n = min(spec.chunk, n_total - done)
        t0 = time.perf_counter()
        state, hist = runner.advance(state, n, done)
        hist = jax.tree.map(lambda x: np.asarray(x)[: spec.n_seeds], hist)
        jax.block_until_ready(state)
        _check_chunk(task, hist, done)
        st.chunks.append(hist._asdict())
        done += n
        if out is not None:
            st.write(learner, state, done, time.perf_counter() - t_start)
        _check_divergence(spec, task, {name: hist}, done - n, warned, report)
        report.chunk(done, n, update_metrics(hist, n - 1), time.perf_counter() - t0)
        if callback is not None:
            for j in range(n):
                callback(done - n + j + 1, update_metrics(hist, j))
    return _histories(st.chunks)


def _run_joint(spec, out, resume, report, devices, callback, force, check_memory):
    parts = spec.parts()
    folders = {k: None if out is None else out / k for k in parts}
    for f in folders.values():
        _check_folder(f, resume, force, report)
    cfgs = spec.configs()
    task = _load_task(spec)
    learner = Learner(task, cfgs[0], joint=cfgs[1:])  # refuses configs that differ
    S, L = spec.n_seeds, len(parts)
    runner = _Runner(learner, L * S, spec.batch_mode, devices)
    runner.check_memory = check_memory
    one = _Runner(learner, S, spec.batch_mode, devices)  # the layout of one study
    if check_memory:
        _check_memory(learner, spec, runner)
    keys = seed_keys(spec.seed, S)
    studies = {
        k: _open(
            p,
            folders[k],
            resume,
            force,
            report,
            task,
            lambda: jax.eval_shape(one.init, keys),
        )
        for k, p in parts.items()
    }
    for st in studies.values():
        st.meta["joint"] = list(parts)  # outside the spec: the fingerprint stands
    if len({st.done for st in studies.values()}) > 1:
        at = ", ".join(f"{k} {st.done}" for k, st in studies.items())
        report.note(
            f"the learners' folders are at different updates ({at}): each resumes "
            "as a separate study"
        )
        return {
            k: _run_locked(
                p,
                folders[k],
                (folders[k] / "config.json").exists(),
                report,
                devices,
                callback and (lambda u, m, k=k: callback(u, {k: m})),
                force,
                check_memory,
            )
            for k, p in parts.items()
        }

    def part(state, i):
        """Learner i's runs, as its separate study's state (config index 0)."""
        rows = jax.tree.map(lambda x: x[i * S : (i + 1) * S], state)
        return one.pad(rows._replace(learner_idx=jnp.zeros_like(rows.learner_idx)))

    done, n_total = next(iter(studies.values())).done, spec.learner.n_updates
    t_start = time.perf_counter()
    report.start(done)
    if done == 0 and all(st.state is None for st in studies.values()):
        idx = jnp.repeat(jnp.arange(L, dtype=jnp.int32), S)
        state = runner.init(jnp.tile(keys, (L, 1)), idx)
    else:
        rows = [
            jax.tree.map(lambda x: x[:S], st.state)._replace(
                learner_idx=jnp.full((S,), i, jnp.int32)
            )
            for i, st in enumerate(studies.values())
        ]
        state = runner.pad(jax.tree.map(lambda *x: jnp.concatenate(x), *rows))
    for i, st in enumerate(studies.values()):
        st.level_config(learner, part(state, i), 0.0)
    warned = set()
    while done < n_total:
        n = min(spec.chunk, n_total - done)
        t0 = time.perf_counter()
        state, hist = runner.advance(state, n, done)
        hist = jax.tree.map(lambda x: np.asarray(x)[: L * S], hist)
        jax.block_until_ready(state)
        _check_chunk(task, hist, done)
        hists = {}
        for i, (k, st) in enumerate(studies.items()):
            hists[k] = jax.tree.map(lambda x, i=i: x[i * S : (i + 1) * S], hist)
            st.chunks.append(hists[k]._asdict())
        done += n
        if out is not None:
            for i, st in enumerate(studies.values()):
                st.write(learner, part(state, i), done, time.perf_counter() - t_start)
        _check_divergence(spec, task, hists, done - n, warned, report)
        report.chunk(done, n, update_metrics(hist, n - 1), time.perf_counter() - t0)
        if callback is not None:
            for j in range(n):
                callback(
                    done - n + j + 1,
                    {k: update_metrics(h, j) for k, h in hists.items()},
                )
    return {k: _histories(st.chunks) for k, st in studies.items()}


def _check_memory(learner: Learner, spec: StudySpec, runner: _Runner) -> None:
    est = estimate_bytes(learner, runner.n_padded, runner.concurrent)
    have = available_bytes()
    if have is not None and est["total"] > have:
        parts = ", ".join(f"{k} {gb(v)}" for k, v in est.items() if k != "total")
        raise ResultsError(
            f"this study needs at least {gb(est['total'])} ({parts}) but "
            f"{gb(have)} are available on {jax.default_backend()}: use fewer "
            f"seeds (--seeds, now {spec.n_seeds}), updates (--updates, now "
            f"{spec.learner.n_updates}), rollouts (--rollouts, now "
            f"{spec.learner.n_rollouts}) or a shorter --horizon; the CSM database "
            "grows with the updates"
        )


def _results_arrays(chunks: list[dict], meta: dict) -> dict:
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


def _db_arrays(learner: Learner, state, n_seeds: int) -> dict:
    db = jax.device_get(csm_database(learner, state))
    mask = jax.vmap(lambda d: csm.selection_mask(learner.csm_cfg, d))(db)
    out = {key: np.asarray(getattr(db, f))[:n_seeds] for f, key in DB_KEYS.items()}
    out["db_mask"] = np.asarray(mask)[:n_seeds]
    return out


def load_config(out_dir: str | os.PathLike) -> dict:
    """Reads ``config.json`` of a study folder, with clear errors."""
    _check_folder_arg(out_dir, "load_config")
    path = Path(out_dir) / "config.json"
    if not path.exists():
        raise ResultsError(f"no study in {out_dir}: {path.name} is missing")
    try:  # a regular file, bounded in size and depth (io.read_json)
        meta = read_json(path, MAX_CONFIG_BYTES)
    except UnsafeFileError as e:
        raise ResultsError(str(e)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ResultsError(f"{path} is unreadable or truncated: {e}") from e
    if not isinstance(meta, dict):
        raise ResultsError(
            f"{path} is not a study's config: it holds a {type(meta).__name__}, "
            "not an object"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise ResultsError(
            f"{path} has format version {meta.get('format_version')!r}; this aicsm_jax "
            f"reads version {FORMAT_VERSION}"
        )
    missing = [k for k in ("spec", "updates_done") if k not in meta]
    if missing:
        raise ResultsError(f"{path} is not a study's config: it lacks {missing}")
    try:
        spec = StudySpec.from_json(meta["spec"])
        spec.check()
    except ValueError as e:
        raise ResultsError(f"{path}: {e}") from None
    done = meta["updates_done"]
    if (
        isinstance(done, bool)
        or not isinstance(done, int)
        or not 0 <= done <= spec.learner.n_updates
    ):
        raise ResultsError(
            f"{path} records updates_done {done!r}; expected an integer in [0, "
            f"{spec.learner.n_updates}]: the file was damaged or edited"
        )
    if "fingerprint" in meta and not isinstance(meta["fingerprint"], str):
        raise ResultsError(
            f"{path} records fingerprint {meta['fingerprint']!r}; expected a string"
        )
    if "fingerprint" in meta and meta["fingerprint"] not in fingerprints_of(
        meta["spec"]
    ):  # the spec was edited (its learner, seed, ...) after it was written
        raise ResultsError(
            f"{path} has fingerprint {meta['fingerprint']} but its spec gives "
            f"{fingerprint(spec)}: the file was edited by hand"
        )
    if not isinstance(meta.get("complete", False), bool) or (
        meta.get("complete", False) and done != spec.learner.n_updates
    ):
        raise ResultsError(
            f"{path} records complete {meta.get('complete')!r} with {done} of "
            f"{spec.learner.n_updates} updates done: the file was damaged or edited"
        )
    return meta


def no_fingerprint(out_dir, resume: bool = False) -> str:
    """The refusal of a config.json without its fingerprint."""
    how = (
        "pass force=True (--force) to adopt it: its files are then checked "
        "against this study's fingerprint"
        if resume
        else "resume it once with --resume --force to adopt it (its files are "
        "checked against its spec's fingerprint)"
    )
    return (
        f"{out_dir}/config.json has no fingerprint, so nothing shows that its "
        f"checkpoint and results are this study's; {how}"
    )


def spec_diff(old: dict, new: dict) -> str:
    """The fields two spec JSONs differ in, as ``a.b: old -> new`` (a few)."""

    def flat(d, pre=""):
        if not isinstance(d, dict):
            return {pre: d}
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{pre}{k}."))
        return out

    a = {k.rstrip("."): v for k, v in flat(canonical(old)).items()}
    b = {k.rstrip("."): v for k, v in flat(canonical(new)).items()}
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k, "-") != b.get(k, "-"))
    shown = [f"{k}: {a.get(k, '(none)')!r} -> {b.get(k, '(none)')!r}" for k in keys[:4]]
    more = f" and {len(keys) - 4} more" if len(keys) > 4 else ""
    return "spec differs in " + "; ".join(shown) + more


def _number(v, default: float) -> float:
    """A finite float of ``v``, else ``default`` (bookkeeping, never a result)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if np.isfinite(v) else default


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


def _check_grid(path: Path, arrays: dict, meta: dict, need: int) -> None:
    """Refuses a task grid other than the config's, task parameters outside it,
    and CSM databases of the wrong shape or with non-finite entries."""
    S = StudySpec.from_json(meta["spec"]).n_seeds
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
        and arrays["db_taus"].shape[2] == grid.shape[1]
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
    taus = arrays["db_taus"][valid]
    if ((taus < lo) | (taus > hi)).any():
        raise ResultsError(
            f"{path}: db_taus holds parameters outside the task's grid: the file "
            "was damaged or edited"
        )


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
    _check_folder_arg(out_dir, "load_results")
    meta = load_config(out_dir) if _meta is None else _meta
    if "fingerprint" not in meta:
        raise ResultsError(no_fingerprint(out_dir))
    path = Path(out_dir) / "results.npz"
    if not path.exists():  # anything else there is refused by _read_npz
        raise ResultsError(f"no results in {out_dir}: {path.name} is missing")
    try:  # known members only, each no larger than the file (io.read_npz)
        arrays = _read_npz(path, RESULTS_MEMBERS.__contains__)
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
            f"{path} has format version {int(arrays['format_version'])}; this aicsm_jax "
            f"reads version {FORMAT_VERSION}"
        )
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
