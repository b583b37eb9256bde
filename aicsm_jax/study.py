"""Many seeds of a learner at once, over all local devices, with results on disk.

A study runs ``n_seeds`` independent runs of one learner as one program: seeds
are sharded over the local devices (``jax.sharding``; one process) and, on each
device, batched by the batching switch (``vmap`` on a GPU, ``lax.map`` on the
CPU). The budget of policy updates is cut into chunks; after each chunk the
carried state and the histories so far are written atomically, so an
interrupted study resumes (``resume=True``) without repeating or losing a
finished chunk.

Files in the output folder:
- ``config.json``: the study spec, the seeds, package versions, device, progress.
- ``checkpoint.npz``: the carried learner state after the last finished chunk.
- ``results.npz``: the histories (seeds, updates, ...) of the finished chunks.
"""

from __future__ import annotations

import dataclasses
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

from aicsm_jax import batching
from aicsm_jax.io import write_json as _write_json
from aicsm_jax.io import write_npz as _write_npz
from aicsm_jax.learners import History, Learner, LearnerConfig
from aicsm_jax.tasks import make_task

FORMAT_VERSION = 1


class ResultsError(RuntimeError):
    """A results folder that is missing, truncated, or from another version."""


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
        d = dict(d)
        d["learner"] = LearnerConfig(**d["learner"])
        return StudySpec(**d)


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
    progress: Callable[[str], None] | None = print,
    devices=None,
) -> dict:
    """Runs a study; returns the histories as numpy arrays (seeds first).

    Args:
      spec: what to run.
      out_dir: folder for config, checkpoint and results (None: nothing written).
      resume: continue the study in ``out_dir`` from its last finished chunk.
      progress: called with one line per finished chunk (None: silent).
      devices: devices to shard seeds over (default: all local devices).

    Raises:
      ResultsError: resuming a folder whose config differs or whose files are
        unreadable.
      FileExistsError: ``out_dir`` holds a study and ``resume`` is False.
    """
    say = progress or (lambda _: None)
    out = Path(out_dir) if out_dir is not None else None
    if spec.n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {spec.n_seeds}")
    if spec.chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {spec.chunk}")
    task = make_task(spec.task, **spec.task_kwargs)
    learner = Learner(task, spec.learner)
    runner = _Runner(learner, spec.n_seeds, spec.batch_mode, devices)
    keys = seed_keys(spec.seed, spec.n_seeds)
    n_total = spec.learner.n_updates

    done = 0
    chunks: list[dict] = []
    state = None
    meta = {
        "format_version": FORMAT_VERSION,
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
    if out is not None and (out / "config.json").exists():
        if not resume:
            raise FileExistsError(
                f"{out} already holds a study; pass resume=True (--resume) to continue it "
                "or choose another folder"
            )
        old = load_config(out)
        if old["spec"] != json.loads(json.dumps(spec.to_json(), default=str)):
            raise ResultsError(
                f"{out} holds a different study (spec differs); resume it with the same "
                "settings or choose another folder"
            )
        meta["wall_time_s"] = float(old.get("wall_time_s", 0.0))
        if (out / "checkpoint.npz").exists():
            template = jax.eval_shape(runner.init, keys)
            try:
                with np.load(out / "checkpoint.npz") as ck:
                    arrays = dict(ck)
                done = int(arrays.pop("updates_done"))
                state = _arrays_to_tree(template, arrays)
            except (OSError, zipfile.BadZipFile, KeyError, ValueError, EOFError) as e:
                raise ResultsError(f"{out}/checkpoint.npz is unreadable: {e}") from e
            res = load_results(out, allow_incomplete=True)
            if res["sp_exp"].shape[1] < done:
                raise ResultsError(
                    f"{out}/results.npz holds {res['sp_exp'].shape[1]} updates but the "
                    f"checkpoint {done}: the folder was modified by hand"
                )
            chunks.append({k: res[k][:, :done] for k in History._fields})
            say(f"resuming {out}: {done}/{n_total} policy updates already done")

    t_start = time.perf_counter()
    wall0 = meta["wall_time_s"]
    if state is None:
        state = runner.init(keys)
        if out is not None:
            _write_json(out / "config.json", meta)
    while done < n_total:
        n = min(spec.chunk, n_total - done)
        t0 = time.perf_counter()
        state, hist = runner.advance(state, n, done)
        hist = jax.tree.map(lambda x: np.asarray(x)[: spec.n_seeds], hist)
        jax.block_until_ready(state)
        done += n
        chunks.append(hist._asdict())
        if out is not None:
            meta["updates_done"] = done
            meta["complete"] = done >= n_total
            meta["wall_time_s"] = wall0 + time.perf_counter() - t_start
            meta["peak_device_bytes"] = peak_device_bytes()
            # Results first, then the checkpoint: an interruption between the two
            # leaves results ahead of the checkpoint, and resume cuts them back.
            _write_npz(out / "results.npz", _results_arrays(chunks, meta))
            _write_npz(
                out / "checkpoint.npz",
                {**_tree_to_arrays(state), "updates_done": np.int64(done)},
            )
            _write_json(out / "config.json", meta)
        sp = hist.sp_exp[:, -1]
        sr = hist.success_rate[:, -1]
        say(
            f"[{spec.task}/{spec.learner.learner}] updates {done}/{n_total}: "
            f"SP {sp.mean():.3f} +- {sp.std():.3f}, success {sr.mean() * 100:.0f}% "
            f"({time.perf_counter() - t0:.1f} s)"
        )
    return {k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields}


def _results_arrays(chunks: list[dict], meta: dict) -> dict:
    arrays = {
        k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields
    }
    arrays["format_version"] = np.int32(FORMAT_VERSION)
    arrays["tau_values"] = np.asarray(meta["tau_values"], np.float32)
    arrays["meta_json"] = np.frombuffer(
        json.dumps(meta, default=str).encode(), np.uint8
    )
    return arrays


def load_config(out_dir: str | os.PathLike) -> dict:
    """Reads ``config.json`` of a study folder, with clear errors."""
    path = Path(out_dir) / "config.json"
    if not path.is_file():
        raise ResultsError(f"no study in {out_dir}: {path.name} is missing")
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ResultsError(f"{path} is unreadable or truncated: {e}") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise ResultsError(
            f"{path} has format version {meta.get('format_version')!r}; this aicsm_jax "
            f"reads version {FORMAT_VERSION}"
        )
    return meta


def load_results(out_dir: str | os.PathLike, allow_incomplete: bool = False) -> dict:
    """Returns the histories of a study folder as numpy arrays, plus its meta.

    Raises:
      ResultsError: missing, truncated or foreign-version files, or (unless
        ``allow_incomplete``) a study that has not finished.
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
    if not allow_incomplete and not meta.get("complete", False):
        raise ResultsError(
            f"the study in {out_dir} is unfinished ({meta.get('updates_done')} updates "
            "done); resume it with --resume"
        )
    arrays["meta"] = meta
    return arrays
