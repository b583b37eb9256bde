"""Runs an experiment of the registry into its folder, or plans it (--dry-run).

Every experiment writes ``OUT/<experiment>/<task>/``: PNG figures, then
``result.json`` (config, seeds, versions, device, command, numbers, the
thesis's numbers and the comparisons ``scripts/results_report.py`` turns into
``docs/results.md``). ``result.json`` is written last, so its presence means the
experiment finished; running it again with the same config loads it.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import shutil
import statistics
import time
from pathlib import Path

import numpy as np

from aicsm_jax import study as study_mod
from aicsm_jax.experiments import REGISTRY, csm_optima, lr_curves
from aicsm_jax.experiments.common import (
    COMMON,
    ExperimentError,
    get_task,
    jsonable,
    own_fields,
    steps_per_rollout,
    task_folder,
    task_kwargs,
    write_json,
)
from aicsm_jax.experiments.power_runs import power_key, power_runs
from aicsm_jax.experiments.studies import divergence_of, init_updates
from aicsm_jax.power import default_n_best

SCRIPT = ("python", "scripts/thesis_experiments.py")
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


def resolve_options(name: str, args):
    """The preset of ``--scale``, overridden by the flags given."""
    o = REGISTRY[name].presets[args.scale]
    given = {}
    for f in dataclasses.fields(o):
        v = getattr(args, f.name, None)
        if v is not None and v is not False:
            given[f.name] = tuple(v) if isinstance(v, list) else v
    o = dataclasses.replace(o, **given)
    if hasattr(o, "n_best") and o.n_best is None:
        o = dataclasses.replace(o, n_best=default_n_best(o.rollouts))
    return o


def config_of(o, task_name: str) -> dict:
    """The options as result.json records them (and compares them on reruns)."""
    cfg = {k: getattr(o, k) for k in (*own_fields(o), *COMMON)}
    for k in ("physics", "impl", "preset"):  # the records made before the option match
        if cfg[k] is None:
            del cfg[k]
    cfg["task_kwargs"] = task_kwargs(task_name, o)
    return cfg


def equivalent_command(name: str, task: str, o, out: str, scale: str) -> str:
    """The single-experiment command line that reproduces ``name`` on ``task``."""
    parts = [*SCRIPT, name, "--task", task, "--scale", scale]
    for k in (*own_fields(o), *COMMON):
        v = getattr(o, k)
        if v is None or v is False or (k == "toy_params" and task != "toy"):
            continue
        flag = "--" + k.replace("_", "-")
        if v is True:
            parts.append(flag)
        elif isinstance(v, (list, tuple)):
            parts += [flag, *map(str, v)]
        else:
            parts += [flag, str(v)]
    return shlex.join([*parts, "--out", out])


# -------------------------------------------------------------- the dry run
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


def _learner_fields(o) -> tuple:
    keys = ("init_updates", "delta", "rollouts", "gp_steps", "gp_restarts", *COMMON)
    return tuple(getattr(o, k, None) for k in keys)


def reuses_active_study(name: str, task_name: str, args) -> bool:
    """Whether reward-model / ablation will reuse active-vs-random's active study."""
    if name not in ("reward-model", "ablation"):
        return False
    o, a = resolve_options(name, args), resolve_options("active-vs-random", args)
    path = Path(args.out) / "active-vs-random" / task_folder(task_name) / "result.json"
    if args.exp != "all" and not path.exists():
        return False
    if _learner_fields(o) != _learner_fields(a) or int(a.seeds) < int(o.seeds):
        return False
    if name == "ablation":
        return int(o.updates) == int(a.updates)
    need = init_updates(o, task_name) + int(o.delta) * (int(o.blocks) + 1)
    return int(a.updates) >= need


def shared_power_taus(task_name: str, args) -> np.ndarray | None:
    """With ``all``: csm-optima's and learning-rate's taus of a task, if they can share."""
    if args.exp != "all" or task_name != args.task[0]:
        return None
    oc = resolve_options(csm_optima.NAME, args)
    ol = resolve_options(lr_curves.NAME, args)
    task = get_task(task_name, oc)
    if power_key(task, oc) != power_key(task, ol):
        return None
    both = np.concatenate(
        [csm_optima.power_taus(task, oc), lr_curves.power_taus(task, ol)]
    )
    return np.unique(both)


def run_shared_power(task_name: str, args) -> None:
    """Runs csm-optima's and learning-rate's PoWER of a task as one batch."""
    shared = shared_power_taus(task_name, args)
    done = all(
        (Path(args.out) / e / task_folder(task_name) / "result.json").exists()
        for e in (csm_optima.NAME, lr_curves.NAME)
    )
    if shared is not None and not done:
        o = resolve_options(csm_optima.NAME, args)
        print(f"[power/{task_name}] PoWER from the demo on tau = {shared.tolist()}")
        power_runs(get_task(task_name, o), shared, o)


def check_tau_dims(name: str, task_name: str, task) -> None:
    """Refuses an experiment that assumes a scalar tau on a task with a vector tau
    (``main`` checks its whole plan with it before anything runs).

    Raises:
      ValueError: naming the experiments that do run on such a task.
    """
    k = np.ndim(task.tau_values)
    if k > 1 and not REGISTRY[name].vector_tau:
        ok = [n for n, e in REGISTRY.items() if e.vector_tau]
        raise ValueError(
            f"{name} assumes a scalar task parameter, and {task_name}'s tau has "
            f"{np.shape(task.tau_values)[1]} components; on it run "
            f"{' or '.join(ok)}"
        )


def plan_experiment(name: str, task_name: str, args) -> dict:
    """Prints and returns the --dry-run estimate of one experiment on one task."""
    o = resolve_options(name, args)
    task = get_task(task_name, o)
    skip, n_taus = [], None
    if reuses_active_study(name, task_name, args):
        skip.append("baseline")
    shared = shared_power_taus(task_name, args)
    if shared is not None and name == csm_optima.NAME:
        n_taus = len(shared)
    if shared is not None and name == lr_curves.NAME:
        skip.append("power")
    est = estimate(
        name,
        task,
        o,
        args.step_ms,
        args.world_us,
        tuple(skip),
        n_taus,
        args.c_step_us,
    )
    note = f"  (reuses {', '.join(skip)})" if skip else ""
    print(
        f"{name:17s} {task_name:12s} rollouts {est['rollouts']:>9,d}  physics "
        f"steps {est['physics_steps']:>13,d}  sequential batches "
        f"{est['sequential_rollouts']:>4d}  ~{est['rollout_time_s']:6.0f} s  "
        f"programs {est['programs']}{note}"
    )
    print(f"    {equivalent_command(name, task_name, o, args.out, args.scale)}")
    reuse = reuse_note(name, task_name, args)
    if reuse:
        print(f"    {reuse}")
    return {**est, "reuses_out": reuse is not None and reuse.startswith("REUSED")}


# ------------------------------------------------------------------ the run
def _changed(path: Path, config: dict) -> tuple[dict, set[str]]:
    """The finished result at ``path`` and the settings ``config`` changes;
    raises ``ExperimentError`` where it is unreadable or no experiment's result."""
    try:
        old = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ExperimentError(
            f"{path} is unreadable or truncated ({e}); pass --force to "
            "compute it again, or another --out"
        ) from None
    if not isinstance(old, dict) or not isinstance(old.get("config", {}), dict):
        raise ExperimentError(
            f"{path} is not an experiment's result; pass --force to compute "
            "it again, or another --out"
        )
    new_cfg = jsonable(config)
    changed = {
        k
        for k in set(new_cfg) | set(old.get("config", {}))
        if new_cfg.get(k) != old.get("config", {}).get(k)
    }
    return old, changed


def reuse_note(name: str, task_name: str, args) -> str | None:
    """What ``run_experiment`` would take from ``--out`` (for --dry-run), or None
    where it computes everything afresh."""
    out = Path(args.out) / name / task_folder(task_name)
    if args.force:
        return f"--force: {out} is emptied and computed again" if out.exists() else None
    path = out / "result.json"
    if path.exists():
        _, changed = _changed(path, config_of(resolve_options(name, args), task_name))
        if not changed and not args.reanalyse:
            return (
                f"REUSED: {path} is done with these settings; nothing is computed "
                "(pass --force or a fresh --out to compute it again)"
            )
        if not changed <= set(REGISTRY[name].reanalysable):
            return (
                f"REFUSED: {path} was made with other settings "
                f"({', '.join(sorted(changed))}); pass --force or another --out"
            )
        return f"REUSED: the studies of {path} are analysed again, not run"
    studies = sorted(out.rglob("config.json")) if out.exists() else []
    if studies:
        return (
            f"REUSED: {len(studies)} studies already in {out} are loaded or resumed "
            "where their settings match (pass --force or a fresh --out to compute "
            "them again)"
        )
    return None


def _earlier(name: str, path: Path, config: dict, args) -> dict | None:
    """A finished result this run re-analyses, None to run.

    Raises:
      ExperimentError: a result made with settings that are not re-analysable.
    """
    old, changed = _changed(path, config)
    if not changed and not args.reanalyse:
        return old
    if not changed <= set(REGISTRY[name].reanalysable):
        raise ExperimentError(
            f"{path} was made with other settings ({', '.join(sorted(changed))});"
            " pass --force or another --out"
        )
    # New analysis code (--reanalyse), or only which variants or seed subsets
    # are reported changed: analyse again; each study folder is reused where
    # its own settings match, and the earlier run stays on record.
    why = ", ".join(sorted(changed)) + " changed" if changed else "--reanalyse"
    print(f"[{name}/{path.parent.name}] {why}: analysing again")
    return {**old, "_reanalyse": True}


def run_experiment(name: str, task_name: str, args) -> dict:
    """Runs one experiment on one task and writes its folder; returns result.json."""
    e = REGISTRY[name]
    o = resolve_options(name, args)
    task = get_task(task_name, o)
    out = Path(args.out) / name / task_folder(task_name)
    cmd = equivalent_command(name, task_name, o, args.out, args.scale)
    config = config_of(o, task_name)
    path = out / "result.json"
    earlier = None
    if path.exists() and not args.force:
        earlier = _earlier(name, path, config, args)
        if not earlier.pop("_reanalyse", False):
            print(f"[{name}/{task_name}] already done: {path}")
            return earlier
    if args.force and out.exists():
        for p in out.glob("*"):
            if p.is_file():
                p.unlink()
            else:
                shutil.rmtree(p)
    print(f"[{name}/{task_name}] {cmd}")
    t0 = time.perf_counter()
    body = e.run(task, o, out)
    wall = time.perf_counter() - t0
    if "studies" in body and "divergence" not in body:  # what diverged
        body["divergence"] = divergence_of(body["studies"])
    result = {
        "experiment": name,
        "thesis_section": e.section,
        "task": task_name,
        "command": shlex.join(getattr(args, "prog", SCRIPT) + tuple(args.argv)),
        "equivalent_command": cmd,
        "config": config,
        "seeds": {
            "base_seed": int(o.seed),
            "n_seeds": int(o.seeds),
            "key_of_seed_i": "jax.random.fold_in(PRNGKey(base_seed), i)",
        },
        "versions": study_mod.versions(),
        "device": study_mod.device_info(),
        "wall_time_s": wall,
        "physics_steps_per_rollout": steps_per_rollout(task),
        **body,
    }
    if earlier is not None:
        # The studies it reused took their time in earlier runs: the wall time
        # is theirs plus this run's, and each earlier run is kept on record.
        result["wall_time_s"] = wall + float(earlier.get("wall_time_s", 0.0))
        result["earlier_runs"] = [
            *earlier.get("earlier_runs", []),
            {
                k: earlier.get(k)
                for k in ("command", "config", "device", "versions", "wall_time_s")
            },
        ]
    write_json(path, result)
    print(
        f"[{name}/{task_name}] {body['summary']}  "
        f"({wall:.1f} s, {body['rollouts']:,d} rollouts)"
    )
    return result
