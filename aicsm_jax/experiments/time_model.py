"""The --dry-run time model: rollouts, physics steps and seconds of a plan.

An experiment's ``plan`` lists the batches it runs one after another; this
module turns them into counts and a rollout-time estimate, with MJX's
latency-bound cost per batch or MuJoCo C's cost per step and world, the latter
calibrated on finished records (``calibrate_c_step_us``). Compilation is not
included.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path

from aicsm_jax import _validate
from aicsm_jax.experiments import REGISTRY, csm_optima, lr_curves
from aicsm_jax.experiments.common import steps_per_rollout

# --dry-run time model of MJX: one physics step of a batch of B worlds takes
# STEP_MS + B * WORLD_US / 1000 ms (one H100, 7-joint arm scene: latency-bound
# below a few thousand worlds).
STEP_MS, WORLD_US = 0.8, 0.12
# --dry-run time model of MuJoCo C (--backend c): microseconds per physics step
# and world, the median over 13 finished MuJoCo C records of a 2-core CPU
# (``calibrate_c_step_us``: 7.71; made under the earlier ball-in-a-cup
# defaults, the per-step cost is the same); C runs worlds one after another on
# the CPU's threads, so the time grows with the rollouts, not with the batches.
C_STEP_US = 7.7


@dataclasses.dataclass(frozen=True, kw_only=True)
class TimeModel:
    """The --dry-run time model's constants (``estimate``).

    Attributes:
      step_ms: --dry-run time model of MJX: ms per physics step of a small batch.
      world_us: --dry-run time model of MJX: extra us per step per world in a
        batch.
      c_step_us: --dry-run time model of --backend c: us per physics step and
        world.
    """

    step_ms: float = STEP_MS
    world_us: float = WORLD_US
    c_step_us: float = C_STEP_US

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # the one check of these numbers
            _validate.finite(f.name, getattr(self, f.name), 0)


def calibrate_c_step_us(paths) -> float | None:
    """Median wall time per physics step (us) of finished MuJoCo C results.

    Records whose studies all came from other experiments (reward-model
    reading active-vs-random's) are left out: their wall time is not theirs;
    so are records made on a machine with an accelerator (their MuJoCo C ran
    on another CPU).
    """
    per_step = []
    for p in paths:
        try:
            r = json.loads(Path(p).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue  # an unreadable record says nothing of the time
        if not isinstance(r, dict):
            continue
        steps = r.get("physics_steps_per_rollout", 0) * r.get("rollouts", 0)
        if r.get("config", {}).get("backend") != "c" or not steps:
            continue
        if r.get("device", {}).get("backend", "cpu") != "cpu":
            continue
        own = (r.get("experiment"), r.get("task"))  # OUT/<experiment>/<task>/<study>
        studies = list(r.get("studies", {}).values())
        if studies and not any(Path(s).parent.parts[-2:] == own for s in studies):
            continue
        per_step.append(1e6 * float(r["wall_time_s"]) / steps)
    return statistics.median(per_step) if per_step else None


def batches_time(
    seq: list,
    n_steps: int,
    backend: str,
    step_ms: float = STEP_MS,
    world_us: float = WORLD_US,
    c_step_us: float = C_STEP_US,
) -> float:
    """Rollout time (s) of sequential batches [(count, worlds)] by the time
    model (``estimate``), ``n_steps`` physics steps per rollout."""
    if backend == "c":
        return sum(c * b for c, b in seq) * n_steps * c_step_us / 1e6
    return sum(c * n_steps * (step_ms + b * world_us / 1e3) / 1e3 for c, b in seq)


def estimate(
    name: str,
    task,
    o,
    step_ms: float = STEP_MS,
    world_us: float = WORLD_US,
    skip: tuple[str, ...] = (),
    n_taus: int | None = None,
    c_step_us: float = C_STEP_US,
) -> dict:
    """Rollouts, physics steps, programs and a rollout-time estimate (s).

    The batches of the experiment's ``plan`` run one after another; with MJX
    each costs ``step_ms + worlds * world_us / 1000`` ms per physics step, with
    MuJoCo C (``o.backend == "c"``) ``c_step_us`` per physics step and world.
    Compilation is not included.

    Args:
      skip: parts served by another experiment's results: ``"baseline"``
        (ablation's baseline, reward-model's study) or ``"power"`` (PoWER runs
        shared with csm-optima).
    """
    e = REGISTRY[name]
    if name in (csm_optima.NAME, lr_curves.NAME):
        seq = e.plan(task, o, n_taus)
    else:
        seq = e.plan(task, o)
    programs = {"active-vs-random": 2, "ablation": len(seq) // 3}.get(name, 1)
    if "baseline" in skip and name in ("reward-model", "ablation"):
        seq, programs = seq[3:], programs - 1
    if "power" in skip:
        seq, programs = [], 0
    r = sum(c * b for c, b in seq)
    n_steps = steps_per_rollout(task)
    t = batches_time(seq, n_steps, o.backend, step_ms, world_us, c_step_us)
    return {
        "rollouts": int(r),
        "physics_steps": int(r * n_steps),
        "sequential_rollouts": int(sum(c for c, _ in seq)),
        "programs": int(programs),
        "rollout_time_s": float(t) if n_steps else 0.0,
    }
