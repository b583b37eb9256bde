"""Many seeds of a learner at once, over all local devices, with results on disk.

A study runs ``n_seeds`` independent runs of one learner as one program: seeds
are sharded over the local devices (``jax.sharding``; one process) and, on each
device, batched by the batching switch (``vmap`` on a GPU, ``lax.map`` on the
CPU). The budget of policy updates is cut into chunks; after each chunk the
carried state and the histories so far are saved atomically, so an interrupted
study resumes (``resume=True``) without repeating or losing a finished chunk.
What the files hold, how they are checked and how older ones are read is
``aicsm_jax.results``; the loop here only opens a folder and saves to it.

A joint study (``StudySpec.learners``, e.g. active and random) runs several
learners as one program over (learner, seed) pairs, so they share every
sequential physics call; each learner's folder ``OUT/<name>`` holds exactly the
files of its separate study (``config.json`` also lists the learners it ran
with under ``joint``). A single study is the joint study of one learner, in
the same loop, its folder ``OUT`` itself.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from aicsm_jax import batching
from aicsm_jax.io import FolderBusyError, FolderLock
from aicsm_jax.learners import History, Learner
from aicsm_jax.machine import (
    available_bytes,
    check_compiled_memory,
    device_info,
    estimate_bytes,
    gb,
    peak_device_bytes,
    versions,
)
from aicsm_jax.progress import StudyProgress, update_metrics
from aicsm_jax.results import (
    STUDY_FILES,
    ResultsError,
    StudyFolder,
    check_folder,
    csm_database,
    load_config,
    load_results,
    no_fingerprint,
    open_folder,
)
from aicsm_jax.results.exceptions import check_folder_arg
from aicsm_jax.spec import StudySpec, fingerprint, spec_diff
from aicsm_jax.study_checks import (
    DivergenceError,
    allowing_divergence,
    check_chunk,
    check_divergence,
    divergence_allowed,
    load_checked_task,
)

# Names users and the package import from here, wherever they are defined.
__all__ = [
    "STUDY_FILES",
    "DivergenceError",
    "ResultsError",
    "StudyBusyError",
    "StudySpec",
    "allowing_divergence",
    "available_bytes",
    "csm_database",
    "device_info",
    "fingerprint",
    "load_config",
    "load_results",
    "no_fingerprint",
    "peak_device_bytes",
    "run_study",
    "seed_keys",
    "spec_diff",
    "versions",
]


class StudyBusyError(ResultsError, FolderBusyError):
    """Another study holds the output folder."""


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
    check_folder_arg(out_dir, "run_study", none=True)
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
    label = f"{spec.task_name}/{'+'.join(_parts(spec, out))}"
    report = StudyProgress(progress, spec.learner.n_updates, label)
    opts = _Options(out, resume, force, check_memory, report, devices, callback)
    if allow_divergence is None:
        allow_divergence = divergence_allowed()
    try:
        return _run_locked(spec, opts, allow_divergence)
    finally:
        report.close()


def _run_locked(spec: StudySpec, opts: _Options, allow_divergence: bool):
    """``_run`` with the study's folders locked and divergence allowed as said."""
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(allowing_divergence(allow_divergence))
            for p in _parts(spec, opts.out).values():
                if p.folder is not None:
                    stack.enter_context(FolderLock(p.folder))
            return _run(spec, opts)
    except FolderBusyError as e:
        raise StudyBusyError(str(e)) from None


@dataclass(frozen=True)
class _Options:
    """How ``run_study`` was asked to run a spec (the caller's, not the spec's)."""

    out: Path | None  # the study's folder (a joint study's: its learners' parent)
    resume: bool
    force: bool
    check_memory: bool
    report: StudyProgress
    devices: object = None
    callback: Callable[[int, dict], None] | None = None


@dataclass(frozen=True)
class _Part:
    """One learner of a study: the spec of its single study and its folder."""

    spec: StudySpec
    folder: Path | None


def _parts(spec: StudySpec, out: Path | None) -> dict[str, _Part]:
    """The learners by the name their progress and warnings use.

    A single study is named by its folder where it has one (an ablation
    variant's folder says which variant) and writes into it; a joint one's
    learners by their folders ``out/<name>`` (``spec.parts()``).
    """
    if not spec.learners:
        name = (out.name if out is not None else "") or spec.learner.learner
        return {name: _Part(spec, out)}
    return {
        k: _Part(p, None if out is None else out / k) for k, p in spec.parts().items()
    }


def _run(spec: StudySpec, opts: _Options):
    """The study of ``spec`` in its locked folders: one learner or several."""
    parts = _parts(spec, opts.out)
    for p in parts.values():
        check_folder(p.folder, opts.resume, opts.force, opts.report.note)
    cfgs = spec.configs()
    task = load_checked_task(spec)
    learner = Learner(task, cfgs[0], joint=cfgs[1:])  # refuses configs that differ
    S, L = spec.n_seeds, len(parts)
    runner = _Runner(learner, L * S, spec.batch_mode, opts.devices)
    runner.check_memory = opts.check_memory
    # the layout of one learner's study (its checkpoint's)
    one = runner if L == 1 else _Runner(learner, S, spec.batch_mode, opts.devices)
    if opts.check_memory:
        _check_memory(learner, spec, runner)
    keys = seed_keys(spec.seed, S)
    studies = {
        k: open_folder(
            p.spec,
            p.folder,
            resume=opts.resume,
            force=opts.force,
            note=opts.report.note,
            task=task,
            keys=keys,
            template=lambda i=i: learner.part_state(jax.eval_shape(one.init, keys), i),
        )
        for i, (k, p) in enumerate(parts.items())
    }
    if spec.learners:
        for st in studies.values():
            st.meta["joint"] = list(parts)  # outside the spec: the fingerprint stands
    if len({st.done for st in studies.values()}) > 1:
        return _run_apart(parts, studies, opts)
    hists = _loop(spec, opts, task, learner, (runner, one), studies, keys)
    return hists if spec.learners else next(iter(hists.values()))


def _run_apart(parts: dict, studies: dict, opts: _Options) -> dict:
    """A joint study whose folders an interruption left at different updates:
    each resumes as a separate study."""
    at = ", ".join(f"{k} {st.done}" for k, st in studies.items())
    opts.report.note(
        f"the learners' folders are at different updates ({at}): each resumes "
        "as a separate study"
    )
    out = {}
    for k, p in parts.items():
        callback = opts.callback and (lambda u, m, k=k: opts.callback(u, {k: m}))
        resume = (p.folder / "config.json").exists()
        part = dataclasses.replace(opts, out=p.folder, resume=resume, callback=callback)
        out[k] = _run(p.spec, part)
    return out


def _loop(spec, opts, task, learner, runners, studies: dict, keys) -> dict:
    """The chunks of a study of ``len(studies)`` learners, each saved to its
    folder after each chunk; returns each learner's histories."""
    runner, one = runners
    S, L, report = spec.n_seeds, len(studies), opts.report

    def part(state, i):
        """Learner i's runs, as its separate study's state."""
        if L == 1:
            return state
        rows = jax.tree.map(lambda x: x[i * S : (i + 1) * S], state)
        return one.pad(learner.part_state(rows, i))

    done, n_total = next(iter(studies.values())).done, spec.learner.n_updates
    t_start = time.perf_counter()
    report.start(done)
    state = _start_state(runner, list(studies.values()), keys, done)
    for i, st in enumerate(studies.values()):
        st.level_config(learner, part(state, i), 0.0)
    warned = set()
    while done < n_total:
        n = min(spec.chunk, n_total - done)
        t0 = time.perf_counter()
        state, hist = runner.advance(state, n, done)
        hist = jax.tree.map(lambda x: np.asarray(x)[: L * S], hist)
        jax.block_until_ready(state)
        check_chunk(task, hist, done)
        hists = {}
        for i, (k, st) in enumerate(studies.items()):
            hists[k] = hist if L == 1 else _rows(hist, i * S, (i + 1) * S)
            st.chunks.append(hists[k]._asdict())
        done += n
        if opts.out is not None:
            for i, st in enumerate(studies.values()):
                st.save(learner, part(state, i), done, time.perf_counter() - t_start)
        check_divergence(spec, task, hists, done - n, warned, report)
        report.chunk(done, n, update_metrics(hist, n - 1), time.perf_counter() - t0)
        if opts.callback is not None:
            _call_back(opts.callback, hists, done - n, n, bool(spec.learners))
    return {k: _histories(st.chunks) for k, st in studies.items()}


def _start_state(runner: _Runner, studies: list[StudyFolder], keys, done: int):
    """The state the loop starts from: fresh runs, or the resumed states of
    the learners' folders as one batch (learner i's config index i, in the
    joint learner's layout)."""
    L, S = len(studies), keys.shape[0]
    if done == 0 and all(st.state is None for st in studies):
        idx = jnp.repeat(jnp.arange(L, dtype=jnp.int32), S)
        return runner.init(jnp.tile(keys, (L, 1)), idx)
    if L == 1:
        return studies[0].state
    rows = [
        runner.learner.joint_state(jax.tree.map(lambda x: x[:S], st.state), i)
        for i, st in enumerate(studies)
    ]
    return runner.pad(jax.tree.map(lambda *x: jnp.concatenate(x), *rows))


def _rows(hist: History, lo: int, hi: int) -> History:
    return jax.tree.map(lambda x: x[lo:hi], hist)


def _call_back(callback, hists: dict, before: int, n: int, joint: bool) -> None:
    """``callback(update, metrics)`` for each update of the chunk; a joint
    study's metrics are a dict of them per learner folder name."""
    for j in range(n):
        metrics = {k: update_metrics(h, j) for k, h in hists.items()}
        callback(before + j + 1, metrics if joint else next(iter(metrics.values())))


def _histories(chunks: list[dict]) -> dict:
    return {k: np.concatenate([c[k] for c in chunks], axis=1) for k in History._fields}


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
