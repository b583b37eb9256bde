"""``config.json``: a study's spec, fingerprint, seeds, versions and progress.

The config is the file the others are checked against: ``results.npz`` and
``checkpoint.npz`` must carry its fingerprint, and hold at least the updates it
records as done. It is written last of the three after a chunk, so an
interruption leaves it behind the others (resume brings it level), never ahead.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from aicsm_jax.io import UnsafeFileError, read_json
from aicsm_jax.machine import device_info, versions
from aicsm_jax.results.exceptions import ResultsError, check_folder_arg
from aicsm_jax.spec import (
    FORMAT_VERSION,
    StudySpec,
    canonical,
    fingerprint,
    fingerprints_of,
    spec_diff,
)

# A config.json larger than this is no study's (a million seeds' keys are 30 MB).
MAX_CONFIG_BYTES = 64 * 2**20


def new_config(spec: StudySpec, task, keys) -> dict:
    """The config of a study at update 0 (``keys``: its seeds' keys)."""
    return {
        "format_version": FORMAT_VERSION,
        "fingerprint": fingerprint(spec),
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


def load_config(out_dir: str | os.PathLike) -> dict:
    """Reads ``config.json`` of a study folder, with clear errors."""
    check_folder_arg(out_dir, "load_config")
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
    _check_progress(path, meta, spec)
    return meta


def _check_progress(path: Path, meta: dict, spec: StudySpec) -> None:
    """Refuses a config whose updates done, fingerprint or completion are not
    what its spec allows (the file was damaged or edited)."""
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


def resumed_config(
    meta: dict, spec: StudySpec, out: Path, force: bool, note: Callable[[str], None]
) -> dict:
    """The config in ``out`` that ``spec`` resumes, checked against it.

    ``meta`` (the new config, ``new_config``) takes the stored spec and
    fingerprint where they name the same study under an older hash
    (``spec.ADDED_FIELDS``), and the wall time so far. ``note``: how an adopted
    config without a fingerprint is told.
    """
    fp = meta["fingerprint"]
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
        # results must still carry it, checked as always.
        note(f"adopting {out}/config.json, which had no fingerprint")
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
    meta["wall_time_s"] = _number(old.get("wall_time_s", 0.0), 0.0)
    return old


def _number(v, default: float) -> float:
    """A finite float of ``v``, else ``default`` (bookkeeping, never a result)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if np.isfinite(v) else default
