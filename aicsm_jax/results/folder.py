"""A study's folder as the chunk loop sees it: ``open_folder`` restores, ``save``.

After each chunk the loop calls ``StudyFolder.save``, which writes the results,
then the checkpoint, then the config (each atomically): an interruption between
them leaves results ahead of the checkpoint (resume cuts them back) or the
config behind both (resume rewrites it, ``level_config``). ``open_folder``
reads the three back on resume and checks them against each other.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from aicsm_jax.io import remove_stale_tmp
from aicsm_jax.io import write_json as _write_json
from aicsm_jax.io import write_npz as _write_npz
from aicsm_jax.learners import History, Learner
from aicsm_jax.machine import peak_device_bytes
from aicsm_jax.results.checkpoint import checkpoint_arrays, read_checkpoint
from aicsm_jax.results.exceptions import ResultsError
from aicsm_jax.results.histories import db_arrays, load_results, results_arrays
from aicsm_jax.results.study_config import load_config, new_config, resumed_config
from aicsm_jax.spec import StudySpec

# The files of a study folder (the temporary files of their writes are the only
# ones start-up cleans).
STUDY_FILES = ("config.json", "checkpoint.npz", "results.npz")


@dataclass
class StudyFolder:
    """One study's folder: its meta, finished chunks and resumed state."""

    spec: StudySpec
    out: Path | None
    meta: dict
    chunks: list = field(default_factory=list)
    done: int = 0
    state: object = None  # the resumed learner state (None: start afresh)
    wall0: float = 0.0

    def save(self, learner: Learner, state, done: int, seconds: float) -> None:
        """Writes the results, checkpoint and config after ``done`` updates."""
        meta, fp = self.meta, self.meta["fingerprint"]
        meta["updates_done"] = done
        meta["complete"] = done >= self.spec.learner.n_updates
        meta["wall_time_s"] = self.wall0 + seconds
        meta["peak_device_bytes"] = peak_device_bytes()
        # Results first, then the checkpoint, then the config (module doc).
        _write_npz(
            self.out / "results.npz",
            {
                **results_arrays(self.chunks, meta),
                **db_arrays(learner, state, self.spec.n_seeds),
            },
        )
        _write_npz(self.out / "checkpoint.npz", checkpoint_arrays(state, done, fp))
        _write_json(self.out / "config.json", meta)

    def level_config(self, learner: Learner, state, seconds: float) -> None:
        """A fresh study writes its config; a resumed one whose config is behind
        its checkpoint (killed between the two) brings the config level."""
        if self.out is None:
            return
        if self.state is None:
            _write_json(self.out / "config.json", self.meta)
        elif load_config(self.out)["updates_done"] != self.done:
            self.save(learner, state, self.done, seconds)


def check_folder(
    out: Path | None, resume: bool, force: bool, note: Callable[[str], None]
) -> None:
    """Refuses, before anything is built, a folder this study may not write."""
    if out is None:
        return
    removed = remove_stale_tmp(out, STUDY_FILES)
    if removed:
        note(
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


def open_folder(
    spec: StudySpec,
    out: Path | None,
    *,
    resume: bool,
    force: bool,
    note: Callable[[str], None],
    task,
    keys,
    template: Callable,
) -> StudyFolder:
    """The meta of a study and, when resuming, its chunks and state.

    ``keys``: the seeds' keys (recorded in the config); ``template``: returns
    the shape of the learner state (``jax.eval_shape`` of the runner's init).
    """
    st = StudyFolder(spec, out, new_config(spec, task, keys))
    if out is None or not resume or not (out / "config.json").exists():
        return st
    meta = st.meta
    old = resumed_config(meta, spec, out, force, note)
    st.wall0 = meta["wall_time_s"]
    n_total = spec.learner.n_updates
    if (out / "checkpoint.npz").exists():
        fps = (meta["fingerprint"], old["fingerprint"])
        st.done, st.state = read_checkpoint(
            out / "checkpoint.npz", fps, n_total, template
        )
        res = load_results(out, allow_incomplete=True, _min_updates=st.done, _meta=old)
        st.chunks.append({k: res[k][:, : st.done] for k in History._fields})
        note(f"resuming {out}: {st.done}/{n_total} policy updates already done")
    elif old["updates_done"] > 0 and not force:
        raise ResultsError(
            f"cannot resume {out}: its checkpoint.npz is missing but config.json "
            f"says {old['updates_done']} updates are done; pass force=True "
            "(--force) to start again from update 0"
        )
    return st
