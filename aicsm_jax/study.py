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
- ``checkpoint.npz``: the carried learner state after the last finished chunk.
- ``results.npz``: the histories (seeds, updates, ...) of the finished chunks
  and each seed's CSM database after the last of them (``db_*``).
- ``.aicsm_jax.lock``: the lock a running study holds on the folder.

``results.npz`` and ``checkpoint.npz`` carry the fingerprint of the study that
wrote them (a hash of its spec); loading and resuming check it against
``config.json``, so files of another study are refused, not mixed in.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import platform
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

from aicsm_jax import batching, csm
from aicsm_jax.io import FolderBusyError, FolderLock, remove_stale_tmp
from aicsm_jax.io import write_json as _write_json
from aicsm_jax.io import write_npz as _write_npz
from aicsm_jax.learners import History, Learner, LearnerConfig
from aicsm_jax.progress import StudyProgress, update_metrics
from aicsm_jax.tasks import make_task

FORMAT_VERSION = 1
SEED_LIMIT = 2**32  # jax.random.PRNGKey keeps 32 bits of a seed

# The CSM database of each seed, saved in results.npz: Database field -> key.
DB_KEYS = {
    "taus": "db_taus",
    "thetas": "db_thetas",
    "valid": "db_valid",
    "stamp": "db_stamp",
}


class ResultsError(RuntimeError):
    """A results folder that is missing, truncated, from another version or
    another study, or that cannot be resumed as asked."""


class StudyBusyError(ResultsError, FolderBusyError):
    """Another study holds the output folder."""


@dataclass(frozen=True)
class StudySpec:
    """What a study runs.

    Attributes:
      task: task name (``ball_in_cup``, ``basketball``, ``toy``).
      learner: the learner's settings.
      n_seeds: independent runs.
      seed: base seed; run i uses ``jax.random.fold_in(PRNGKey(seed), i)``.
      chunk: policy updates per chunk (progress and checkpoint granularity).
      task_kwargs: keyword arguments of the task (e.g. ``{"horizon": 1.0}``).
      batch_mode: ``auto`` | ``vmap`` | ``map`` for the seeds on one device.
    """

    task: str
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    n_seeds: int = 2
    seed: int = 0
    chunk: int = 5
    task_kwargs: dict = field(default_factory=dict)
    batch_mode: str = "auto"

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        return d

    @staticmethod
    def from_json(d: dict) -> StudySpec:
        """The spec of ``to_json``; ValueError for anything else."""
        try:
            d = dict(d)
            d["learner"] = LearnerConfig(**d["learner"])
            return StudySpec(**d)
        except (TypeError, KeyError, ValueError) as e:
            raise ValueError(f"not a study spec: {e}") from None

    def check(self) -> None:
        """Raises ValueError for settings that cannot run (before anything is built)."""
        for name in ("n_seeds", "chunk", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise ValueError(f"{name} must be an integer, got {v!r}")  # noqa: TRY004
        if self.n_seeds < 1:
            raise ValueError(f"n_seeds must be >= 1, got {self.n_seeds}")
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {self.chunk}")
        if not 0 <= self.seed < SEED_LIMIT:
            # PRNGKey would keep the low 32 bits: 2**32 would silently be seed 0.
            raise ValueError(
                f"seed must lie in [0, 2**32 - 1] = [0, {SEED_LIMIT - 1}], "
                f"got {self.seed}"
            )
        self.learner.validate()


def _normal_json(obj):
    return json.loads(json.dumps(obj, default=str))


def fingerprint(spec: StudySpec | dict) -> str:
    """A short hash of a study's spec (a StudySpec or its ``to_json``).

    The seeds' keys follow from the spec, so equal fingerprints mean the same
    study, and the same numbers up to the device and versions.
    """
    d = spec.to_json() if isinstance(spec, StudySpec) else spec
    blob = json.dumps(
        {"format_version": FORMAT_VERSION, "spec": _normal_json(d)},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def versions() -> dict:
    """Versions of the packages that decide the numbers."""
    import mujoco
    import optax

    from aicsm_jax import __version__

    out = {
        "aicsm_jax": __version__,
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "optax": optax.__version__,
        "platform": platform.platform(),
    }
    try:
        import importlib.metadata as md

        out["mujoco_mjx"] = md.version("mujoco-mjx")
    except Exception:  # noqa: BLE001
        out["mujoco_mjx"] = "unknown"
    return out


def peak_device_bytes() -> int | None:
    """Peak bytes in use on the first local device, where the backend reports it."""
    try:
        stats = jax.local_devices()[0].memory_stats() or {}
    except Exception:  # noqa: BLE001 - the CPU backend may not report
        return None
    return stats.get("peak_bytes_in_use")


def available_bytes() -> int | None:
    """Memory the study's arrays may use: the devices' limits on an accelerator,
    the host's available memory on the CPU (None where unknown)."""
    if jax.default_backend() != "cpu":
        total = 0
        for d in jax.local_devices():
            try:
                total += int((d.memory_stats() or {}).get("bytes_limit", 0))
            except Exception:  # noqa: BLE001
                return None
        return total or None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def estimate_bytes(learner: Learner, n_seeds: int, concurrent: int) -> dict:
    """A lower bound of the memory a study needs, from its shapes (nothing runs).

    Counts the carried state (twice: the old and the new of a chunk), the
    histories (three times: on the device, gathered, and written), and, per
    seed run at once, the CSM fit's capacity x capacity matrices (about six).

    Returns:
      dict of bytes: ``state``, ``history``, ``temporaries``, ``total``.
    """
    one = jax.eval_shape(learner.init, jax.ShapeDtypeStruct((2,), jnp.uint32))
    state = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(one))
    K, U, C = learner.n_tasks, learner.cfg.n_updates, learner.capacity
    hist = U * (6 + 3 * K) * 4
    out = {
        "state": 2 * n_seeds * state,
        "history": 3 * n_seeds * hist,
        "temporaries": concurrent * 6 * C * C * 4,
    }
    out["total"] = sum(out.values())
    return out


def device_info() -> dict:
    devs = jax.local_devices()
    return {
        "backend": jax.default_backend(),
        "devices": [str(d.device_kind) for d in devs],
        "n_devices": len(devs),
    }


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

        def local_init(keys):
            return batching.batch_map(learner.init, keys, self.mode)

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

    def pad(self, keys: jax.Array) -> jax.Array:
        if self.n_padded == self.n_seeds:
            return keys
        extra = jnp.broadcast_to(
            keys[-1:], (self.n_padded - self.n_seeds, *keys.shape[1:])
        )
        return jnp.concatenate([keys, extra])

    def put(self, tree):
        if self.n_dev == 1:
            return tree
        sharding = NamedSharding(self.mesh, P("seeds"))
        return jax.device_put(tree, sharding)

    def init(self, keys: jax.Array):
        return self._init(self.put(self.pad(keys)))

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

            self._advance[n] = jax.jit(self._sharded(local, n_replicated=1))
        return self._advance[n](self.put(state), jnp.int32(done))


def _tree_to_arrays(tree) -> dict:
    leaves = jax.tree.leaves(tree)
    return {f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)}


def _arrays_to_tree(template, arrays: dict):
    leaves, treedef = jax.tree.flatten(template)
    loaded = [arrays[f"leaf_{i:04d}"] for i in range(len(leaves))]
    for a, t in zip(loaded, leaves):
        if a.shape != t.shape:
            raise ResultsError(
                f"checkpoint does not match this study: a leaf has shape {a.shape}, "
                f"expected {t.shape}"
            )
    return jax.tree.unflatten(treedef, [jnp.asarray(a) for a in loaded])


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
) -> dict:
    """Runs a study; returns the histories as numpy arrays (seeds first).

    Args:
      spec: what to run.
      out_dir: folder for config, checkpoint and results (None: nothing written).
        It is locked for the life of the study: a second study on it fails.
      resume: continue the study in ``out_dir`` from its last finished chunk.
      progress: ``"bar"``: a progress bar with an ETA on stderr, after a
        "compiling" notice; a function: called with one line per finished chunk
        (e.g. ``print``); None: silent (``aicsm_jax.progress``).
      devices: devices to shard seeds over (default: all local devices).
      callback: ``callback(update, metrics)`` for every policy update (1-based),
        once its chunk has finished; ``metrics`` is a dict of per-seed means
        (``aicsm_jax.progress.update_metrics``).
      force: start from update 0 where ``resume`` finds no checkpoint to resume
        from, or where ``out_dir`` holds results without a ``config.json``
        (they are overwritten).
      check_memory: refuse, before anything runs, a study whose estimated
        memory (``estimate_bytes``) exceeds what the devices have.

    Raises:
      ValueError: settings that cannot run (seed outside [0, 2**32), ...).
      ResultsError: resuming a folder whose config differs or whose files are
        unreadable, from another study, or missing (unless ``force``); a study
        too large for memory; ``StudyBusyError`` if another study holds the
        folder.
      FileExistsError: ``out_dir`` holds a study and ``resume`` is False.
      OSError: ``out_dir`` cannot be created or written (found before the
        study is built).
    """
    spec.check()
    label = f"{spec.task}/{spec.learner.learner}"
    report = StudyProgress(progress, spec.learner.n_updates, label)
    out = Path(out_dir) if out_dir is not None else None
    lock = FolderLock(out) if out is not None else contextlib.nullcontext()
    try:
        with lock:
            return _run_locked(
                spec, out, resume, report, devices, callback, force, check_memory
            )
    except FolderBusyError as e:
        raise StudyBusyError(str(e)) from None
    finally:
        report.close()


def _run_locked(spec, out, resume, report, devices, callback, force, check_memory):
    n_total = spec.learner.n_updates
    fp = fingerprint(spec)
    if out is not None:
        removed = remove_stale_tmp(out)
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
    task = make_task(spec.task, **spec.task_kwargs)
    learner = Learner(task, spec.learner)
    runner = _Runner(learner, spec.n_seeds, spec.batch_mode, devices)
    if check_memory:
        _check_memory(learner, spec, runner)
    keys = seed_keys(spec.seed, spec.n_seeds)

    done = 0
    chunks: list[dict] = []
    state = None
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
        "updates_done": 0,
        "complete": False,
        "wall_time_s": 0.0,
    }
    if out is not None and resume and (out / "config.json").exists():
        old = load_config(out)
        if old["spec"] != _normal_json(spec.to_json()):
            raise ResultsError(
                f"{out} holds a different study (spec differs); resume it with the "
                "same settings or choose another folder"
            )
        if old.get("fingerprint", fp) != fp:
            raise ResultsError(
                f"{out}/config.json has fingerprint {old['fingerprint']} but its spec "
                f"gives {fp}: the file was edited by hand"
            )
        meta["wall_time_s"] = float(old.get("wall_time_s", 0.0))
        if (out / "checkpoint.npz").exists():
            template = jax.eval_shape(runner.init, keys)
            try:
                with np.load(out / "checkpoint.npz") as ck:
                    arrays = dict(ck)
                done = int(arrays.pop("updates_done"))
                ck_fp = arrays.pop("fingerprint", None)
                state = _arrays_to_tree(template, arrays)
            except (OSError, zipfile.BadZipFile, KeyError, ValueError, EOFError) as e:
                raise ResultsError(f"{out}/checkpoint.npz is unreadable: {e}") from e
            ck_fp = None if ck_fp is None else str(ck_fp)
            if "fingerprint" in old and ck_fp != fp:
                raise ResultsError(
                    f"{out}/checkpoint.npz is from another study (fingerprint "
                    f"{ck_fp}, this study {fp}); it cannot be resumed from"
                )
            res = load_results(out, allow_incomplete=True, _min_updates=done)
            chunks.append({k: res[k][:, :done] for k in History._fields})
            report.note(f"resuming {out}: {done}/{n_total} policy updates already done")
        elif int(old.get("updates_done", 0)) > 0 and not force:
            raise ResultsError(
                f"cannot resume {out}: its checkpoint.npz is missing but config.json "
                f"says {old['updates_done']} updates are done; pass force=True "
                "(--force) to start again from update 0"
            )

    t_start = time.perf_counter()
    wall0 = meta["wall_time_s"]

    def write(state, done):
        meta["updates_done"] = done
        meta["complete"] = done >= n_total
        meta["wall_time_s"] = wall0 + time.perf_counter() - t_start
        meta["peak_device_bytes"] = peak_device_bytes()
        # Results first, then the checkpoint, then the config: an interruption
        # between them leaves results ahead of the checkpoint (resume cuts them
        # back) or the config behind both (resume rewrites it).
        _write_npz(
            out / "results.npz",
            {
                **_results_arrays(chunks, meta),
                **_db_arrays(learner, state, spec.n_seeds),
            },
        )
        _write_npz(
            out / "checkpoint.npz",
            {
                **_tree_to_arrays(state),
                "updates_done": np.int64(done),
                "fingerprint": np.str_(fp),
            },
        )
        _write_json(out / "config.json", meta)

    report.start(done)
    if state is None:
        state = runner.init(keys)
        if out is not None:
            _write_json(out / "config.json", meta)
    elif out is not None:
        # A study killed between the checkpoint and the config of its last
        # chunk has a checkpoint ahead of its config: bring the config level.
        old_done = int(load_config(out).get("updates_done", 0))
        if old_done != done:
            write(state, done)
    while done < n_total:
        n = min(spec.chunk, n_total - done)
        t0 = time.perf_counter()
        state, hist = runner.advance(state, n, done)
        hist = jax.tree.map(lambda x: np.asarray(x)[: spec.n_seeds], hist)
        jax.block_until_ready(state)
        chunks.append(hist._asdict())
        done += n
        if out is not None:
            write(state, done)
        report.chunk(done, n, update_metrics(hist, n - 1), time.perf_counter() - t0)
        if callback is not None:
            for j in range(n):
                callback(done - n + j + 1, update_metrics(hist, j))
    return {k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields}


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e7 else "< 0.01 GB"


def _check_memory(learner: Learner, spec: StudySpec, runner: _Runner) -> None:
    est = estimate_bytes(learner, runner.n_padded, runner.concurrent)
    have = available_bytes()
    if have is not None and est["total"] > have:
        parts = ", ".join(f"{k} {_gb(v)}" for k, v in est.items() if k != "total")
        raise ResultsError(
            f"this study needs at least {_gb(est['total'])} ({parts}) but "
            f"{_gb(have)} are available on {jax.default_backend()}: use fewer "
            f"seeds (--seeds, now {spec.n_seeds}) or updates (--updates, now "
            f"{spec.learner.n_updates}); the CSM database grows with the updates"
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
        prov = csm.add(s.db, learner.tau_eval[s.task_idx][None], s.power.theta)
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
    path = Path(out_dir) / "config.json"
    if not path.is_file():
        raise ResultsError(f"no study in {out_dir}: {path.name} is missing")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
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
        StudySpec.from_json(meta["spec"])
    except ValueError as e:
        raise ResultsError(f"{path}: {e}") from None
    return meta


def load_results(
    out_dir: str | os.PathLike,
    allow_incomplete: bool = False,
    as_frame: bool = False,
    *,
    _min_updates: int | None = None,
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
    meta = load_config(out_dir)
    path = Path(out_dir) / "results.npz"
    if not path.is_file():
        raise ResultsError(f"no results in {out_dir}: {path.name} is missing")
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as e:
        raise ResultsError(f"{path} is unreadable or truncated: {e}") from e
    missing = [k for k in (*History._fields, "format_version") if k not in arrays]
    if missing:
        raise ResultsError(f"{path} lacks {missing}: not an aicsm_jax results file")
    if int(arrays["format_version"]) != FORMAT_VERSION:
        raise ResultsError(
            f"{path} has format version {int(arrays['format_version'])}; this aicsm_jax "
            f"reads version {FORMAT_VERSION}"
        )
    if "fingerprint" in meta:
        got = str(arrays["fingerprint"]) if "fingerprint" in arrays else None
        if got != meta["fingerprint"]:
            raise ResultsError(
                f"{path} is from another study (fingerprint {got}) than "
                f"config.json ({meta['fingerprint']})"
            )
    need = int(meta["updates_done"]) if _min_updates is None else _min_updates
    have = arrays["sp_exp"].shape[1] if arrays["sp_exp"].ndim == 2 else -1
    if have < need:
        raise ResultsError(
            f"{path} holds {have} policy updates but {need} are done by the "
            "study's config and checkpoint: the folder was modified by hand"
        )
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
