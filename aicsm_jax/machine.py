"""What a result was made on: package versions, the devices, their memory.

Every result on disk records ``versions()`` and ``device_info()``; a study checks
its memory estimate (``estimate_bytes``) against ``available_bytes()``.
"""

from __future__ import annotations

import os
import platform
import sys

import jax
import jax.numpy as jnp
import numpy as np


def versions() -> dict:
    """Versions of the packages that decide the numbers."""
    import mujoco
    import optax

    from aicsm_jax._version import __version__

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


def device_info() -> dict:
    """The JAX backend and the local devices (kind and count)."""
    devs = jax.local_devices()
    return {
        "backend": jax.default_backend(),
        "devices": [str(d.device_kind) for d in devs],
        "n_devices": len(devs),
    }


# Bytes per world and control step a rollout holds at least (a planned pose and
# velocity of two joints, float32): the lower bound of its trajectory.
STEP_BYTES = 16


def rollout_bytes(task, n_worlds: int) -> int:
    """A lower bound of the memory of ``n_worlds`` rollouts of ``task`` at once,
    from its control steps (``n_control``; 0 for a task without them)."""
    steps = int(getattr(task, "n_control", 0) or 0)
    return n_worlds * (steps * STEP_BYTES + task.n_params * 4)


def check_rollout(task, n_worlds: int = 1) -> None:
    """Raises MemoryError where ``n_worlds`` rollouts of ``task`` cannot fit
    (``rollout_bytes``), or have more control steps than a compiled loop counts
    (int32), before anything is traced."""
    steps = int(getattr(task, "n_control", 0) or 0)
    fix = "use a shorter --horizon"
    if steps > 2**31 - 1:
        raise MemoryError(
            f"a rollout of {getattr(task, 'name', 'the task')} has {steps} control "
            f"steps, more than 2**31 - 1: {fix}"
        )
    check_fits(
        rollout_bytes(task, n_worlds),
        f"{n_worlds} rollout(s) of {steps} control steps",
        fix,
    )


def estimate_bytes(learner, n_seeds: int, concurrent: int) -> dict:
    """A lower bound of the memory a study needs, from its shapes (nothing runs).

    Counts the carried state (twice: the old and the new of a chunk), the
    histories (three times: on the device, gathered, and written), and, per
    seed run at once, the CSM fit's capacity x capacity matrices (about six)
    and one update's rollouts (``rollout_bytes``, the larger of the policy
    search's and the evaluation's batch).

    Returns:
      dict of bytes: ``state``, ``history``, ``temporaries``, ``rollouts``,
      ``total``.
    """
    one = jax.eval_shape(learner.init, jax.ShapeDtypeStruct((2,), jnp.uint32))
    state = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(one))
    K, U, C = learner.n_tasks, learner.cfg.n_updates, learner.capacity
    hist = U * (6 + 3 * K) * 4
    worlds = max(learner.cfg.n_rollouts, K)
    out = {
        "state": 2 * n_seeds * state,
        "history": 3 * n_seeds * hist,
        "temporaries": concurrent * 6 * C * C * 4,
        "rollouts": concurrent * rollout_bytes(learner.task, worlds),
    }
    out["total"] = sum(out.values())
    return out


def compiled_bytes(compiled) -> dict | None:
    """The memory a compiled program needs, from XLA's own analysis (bytes:
    ``arguments``, ``outputs``, ``temporaries``, ``code``, ``total``), or None
    where the backend gives no analysis."""
    try:
        ma = compiled.memory_analysis()
    except Exception:  # noqa: BLE001 - not every backend implements it
        return None
    if ma is None:
        return None
    if isinstance(ma, list | tuple):  # one analysis per device on some versions
        ma = ma[0] if ma else None
        if ma is None:
            return None
    out = {
        "arguments": int(getattr(ma, "argument_size_in_bytes", 0)),
        "outputs": int(getattr(ma, "output_size_in_bytes", 0)),
        "temporaries": int(getattr(ma, "temp_size_in_bytes", 0)),
        "code": int(getattr(ma, "generated_code_size_in_bytes", 0)),
    }
    # Outputs that reuse (alias) their arguments' buffers are not extra memory.
    out["outputs"] = max(0, out["outputs"] - int(getattr(ma, "alias_size_in_bytes", 0)))
    out["total"] = sum(out.values())
    return out


def check_compiled_memory(compiled, what: str) -> dict | None:
    """Raises MemoryError where ``compiled`` needs more than ``available_bytes()``
    (per device: its analysis is of one device's program); returns its needs."""
    need = compiled_bytes(compiled)
    have = available_bytes()
    if need is None or have is None:
        return need
    per_device = have // max(1, len(jax.local_devices()))
    if need["total"] > per_device:
        parts = ", ".join(
            f"{k} {need[k] / 1e9:.3g} GB"
            for k in ("arguments", "outputs", "temporaries")
        )
        raise MemoryError(
            f"{what} needs {need['total'] / 1e9:.3g} GB per device by its compiled "
            f"program ({parts}) but {per_device / 1e9:.3g} GB are available on "
            f"{jax.default_backend()}: use fewer seeds (--seeds) or updates "
            "(--updates), or a smaller --chunk"
        )
    return need


def gb(n: float) -> str:
    """Bytes in GB, for messages."""
    return f"{n / 1e9:.3g} GB" if n >= 1e7 else "< 0.01 GB"


def check_fits(nbytes: float, what: str, fix: str) -> None:
    """Raises MemoryError (one sentence) where ``nbytes`` exceed what this
    machine has (``available_bytes``), before anything is allocated.

    Args:
      what: what needs the memory, e.g. ``"--frames 1000000000"``.
      fix: what to do, e.g. ``"use fewer --frames"``.
    """
    have = available_bytes()
    if have is not None and nbytes > have:
        raise MemoryError(
            f"{what} needs at least {gb(nbytes)} but {gb(have)} are available on "
            f"{jax.default_backend()}: {fix}"
        )
