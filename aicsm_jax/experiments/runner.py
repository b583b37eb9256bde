"""The driver of the experiments: plans, reuses and runs them into their folders.

Every experiment writes ``OUT/<experiment>/<task>/``: PNG figures, then
``result.json`` (config, seeds, versions, device, command, numbers, the
thesis's numbers and the comparisons ``scripts/results_report.py`` turns into
``docs/results.md``). ``result.json`` is written last, so its presence means the
experiment finished; running it again with the same config loads it.

The console (``experiments/command.py``) turns its parsed flags into dataclasses
once (``resolve_all``: every experiment's options, the ``--scale`` preset with
the flags given on top; ``driver_options``: the rest) and hands them to a
``Driver``, which owns the task cache, the reuse of finished results,
``--reanalyse``, ``--dry-run`` and the PoWER runs experiments share. The
experiment modules see their options and task only; the driver raises
``ExperimentError`` (or lets a study's error through), and the console alone
turns errors into an exit.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shlex
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import aicsm_jax.logs  # noqa: F401 - the package's default handler
from aicsm_jax import study as study_mod
from aicsm_jax.experiments import REGISTRY, csm_optima, lr_curves
from aicsm_jax.experiments.common import (
    COMMON,
    ExperimentError,
    jsonable,
    own_fields,
    steps_per_rollout,
    task_kwargs,
    write_json,
)
from aicsm_jax.experiments.power_runs import PowerRunCache, power_key, power_runs
from aicsm_jax.experiments.studies import divergence_of, init_updates
from aicsm_jax.experiments.task_cache import TaskCache
from aicsm_jax.experiments.time_model import TimeModel, estimate
from aicsm_jax.experiments.time_model import batches_time as batches_time
from aicsm_jax.experiments.time_model import (
    calibrate_c_step_us as calibrate_c_step_us,
)
from aicsm_jax.power import default_n_best

log = logging.getLogger(__name__)

SCRIPT = ("python", "scripts/thesis_experiments.py")


# -------------------------------------------------- the console's dataclasses
@dataclasses.dataclass(frozen=True, kw_only=True)
class DriverOptions:
    """What the driver reads beyond the experiments' options: where results go,
    what is reused, the --dry-run time model and the command on record."""

    exp: str  # the subcommand: an experiment's name, or "all"
    tasks: tuple[str, ...] = ("ball_in_cup",)  # --task, in order
    out: str = "runs/experiments"
    scale: str = "full"
    force: bool = False  # recompute finished results
    reanalyse: bool = False  # analyse finished results again from their studies
    time_model: TimeModel = TimeModel()
    command: tuple[str, ...] = SCRIPT  # the command line result.json records


def resolve_options(name: str, args):
    """The preset of ``--scale``, overridden by the flags given."""
    o = REGISTRY[name].presets[args.scale]
    given = {}
    for f in dataclasses.fields(o):
        v = getattr(args, f.name, None)
        if v is not None:  # a flag not given parses to None
            given[f.name] = tuple(v) if isinstance(v, list) else v
    o = dataclasses.replace(o, **given)
    if hasattr(o, "n_best") and o.n_best is None:
        o = dataclasses.replace(o, n_best=default_n_best(o.rollouts))
    return o


def resolve_all(args) -> dict[str, Any]:
    """Every experiment's options under the console's flags (``resolve_options``),
    by name: the driver reads an experiment's own and, where runs are shared,
    its partners'."""
    return {name: resolve_options(name, args) for name in REGISTRY}


def driver_options(args) -> DriverOptions:
    """The console's flags that are no experiment's option, as ``DriverOptions``."""
    return DriverOptions(
        exp=args.exp,
        tasks=tuple(args.task),
        out=str(args.out),
        scale=args.scale,
        force=bool(args.force),
        reanalyse=bool(args.reanalyse),
        time_model=TimeModel(
            step_ms=float(args.step_ms),
            world_us=float(args.world_us),
            c_step_us=float(args.c_step_us),
        ),
        command=tuple(getattr(args, "prog", SCRIPT)) + tuple(args.argv),
    )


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


def _learner_fields(o) -> tuple:
    keys = ("init_updates", "delta", "rollouts", "gp_steps", "gp_restarts", *COMMON)
    return tuple(getattr(o, k, None) for k in keys)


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


def _seeds_and_machine(o, wall: float) -> dict:
    """result.json's seeds, versions, device and wall time, in its order."""
    return {
        "seeds": {
            "base_seed": int(o.seed),
            "n_seeds": int(o.seeds),
            "key_of_seed_i": "jax.random.fold_in(PRNGKey(base_seed), i)",
        },
        "versions": study_mod.versions(),
        "device": study_mod.device_info(),
        "wall_time_s": wall,
    }


class Driver:
    """One console run: every experiment's options, the driver's, the tasks.

    Args:
      options: experiment name -> its resolved options (``resolve_all``).
      d: the driver's options (``driver_options``).
    """

    def __init__(self, options: Mapping[str, Any], d: DriverOptions) -> None:
        self.options, self.d = dict(options), d
        self.tasks = TaskCache()
        self.power = PowerRunCache()  # the PoWER runs experiments share

    def task(self, name: str, task_name: str):
        """The task ``name`` runs on, made once (``TaskCache.get``)."""
        return self.tasks.get(task_name, self.options[name])

    def check(self, name: str, task_name: str) -> None:
        """Loads the task and refuses what cannot run on it, before anything runs.

        Raises:
          TaskError: a task that cannot be loaded.
          ValueError: an experiment for a scalar tau on a vector-tau task.
        """
        check_tau_dims(name, task_name, self.task(name, task_name))

    def folder(self, name: str, task_name: str) -> Path:
        """``OUT/<experiment>/<task folder>``."""
        return Path(self.d.out) / name / self.tasks.folder(task_name)

    # --------------------------------------------------------------- sharing
    def reuses_active_study(self, name: str, task_name: str) -> bool:
        """Whether reward-model / ablation will reuse active-vs-random's active
        study."""
        if name not in ("reward-model", "ablation"):
            return False
        o, a = self.options[name], self.options["active-vs-random"]
        path = self.folder("active-vs-random", task_name) / "result.json"
        if self.d.exp != "all" and not path.exists():
            return False
        if _learner_fields(o) != _learner_fields(a) or int(a.seeds) < int(o.seeds):
            return False
        if name == "ablation":
            return int(o.updates) == int(a.updates)
        need = init_updates(o, task_name) + int(o.delta) * (int(o.blocks) + 1)
        return int(a.updates) >= need

    def shared_power_taus(self, task_name: str) -> np.ndarray | None:
        """With ``all``: csm-optima's and learning-rate's taus of a task, if they
        can share."""
        if self.d.exp != "all" or task_name != self.d.tasks[0]:
            return None
        oc, ol = self.options[csm_optima.NAME], self.options[lr_curves.NAME]
        task = self.task(csm_optima.NAME, task_name)
        if power_key(task, oc) != power_key(task, ol):
            return None
        both = np.concatenate(
            [csm_optima.power_taus(task, oc), lr_curves.power_taus(task, ol)]
        )
        return np.unique(both)

    def run_shared_power(self, task_name: str) -> None:
        """Runs csm-optima's and learning-rate's PoWER of a task as one batch."""
        shared = self.shared_power_taus(task_name)
        done = all(
            (self.folder(e, task_name) / "result.json").exists()
            for e in (csm_optima.NAME, lr_curves.NAME)
        )
        if shared is not None and not done:
            o = self.options[csm_optima.NAME]
            taus = shared.tolist()
            log.info(f"[power/{task_name}] PoWER from the demo on tau = {taus}")
            power_runs(self.task(csm_optima.NAME, task_name), shared, o, self.power)

    # --------------------------------------------------------------- dry run
    def plan_experiment(self, name: str, task_name: str) -> dict:
        """Prints and returns the --dry-run estimate of one experiment on one task."""
        o, d = self.options[name], self.d
        task = self.task(name, task_name)
        skip, n_taus = [], None
        if self.reuses_active_study(name, task_name):
            skip.append("baseline")
        shared = self.shared_power_taus(task_name)
        if shared is not None and name == csm_optima.NAME:
            n_taus = len(shared)
        if shared is not None and name == lr_curves.NAME:
            skip.append("power")
        m = d.time_model
        est = estimate(
            name, task, o, m.step_ms, m.world_us, tuple(skip), n_taus, m.c_step_us
        )
        note = f"  (reuses {', '.join(skip)})" if skip else ""
        log.info(
            f"{name:17s} {task_name:12s} rollouts {est['rollouts']:>9,d}  physics "
            f"steps {est['physics_steps']:>13,d}  sequential batches "
            f"{est['sequential_rollouts']:>4d}  ~{est['rollout_time_s']:6.0f} s  "
            f"programs {est['programs']}{note}"
        )
        log.info(f"    {equivalent_command(name, task_name, o, d.out, d.scale)}")
        reuse = self.reuse_note(name, task_name)
        if reuse:
            log.info(f"    {reuse}")
        return {**est, "reuses_out": reuse is not None and reuse.startswith("REUSED")}

    def reuse_note(self, name: str, task_name: str) -> str | None:
        """What ``run_experiment`` would take from ``--out`` (for --dry-run), or
        None where it computes everything afresh."""
        out = self.folder(name, task_name)
        if self.d.force:
            return (
                f"--force: {out} is emptied and computed again"
                if out.exists()
                else None
            )
        path = out / "result.json"
        if path.exists():
            _, changed = _changed(path, config_of(self.options[name], task_name))
            if not changed and not self.d.reanalyse:
                return (
                    f"REUSED: {path} is done with these settings; nothing is "
                    "computed (pass --force or a fresh --out to compute it again)"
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
                f"REUSED: {len(studies)} studies already in {out} are loaded or "
                "resumed where their settings match (pass --force or a fresh --out "
                "to compute them again)"
            )
        return None

    # ------------------------------------------------------------------- run
    def _earlier(self, name: str, path: Path, config: dict) -> dict | None:
        """A finished result this run re-analyses, None to run.

        Raises:
          ExperimentError: a result made with settings that are not
            re-analysable.
        """
        old, changed = _changed(path, config)
        if not changed and not self.d.reanalyse:
            return old
        if not changed <= set(REGISTRY[name].reanalysable):
            raise ExperimentError(
                f"{path} was made with other settings "
                f"({', '.join(sorted(changed))}); pass --force or another --out"
            )
        # New analysis code (--reanalyse), or only which variants or seed subsets
        # are reported changed: analyse again; each study folder is reused where
        # its own settings match, and the earlier run stays on record.
        why = ", ".join(sorted(changed)) + " changed" if changed else "--reanalyse"
        log.info(f"[{name}/{path.parent.name}] {why}: analysing again")
        return {**old, "_reanalyse": True}

    def run_experiment(self, name: str, task_name: str) -> dict:
        """Runs one experiment on one task and writes its folder; returns
        result.json."""
        e, o, d = REGISTRY[name], self.options[name], self.d
        task = self.task(name, task_name)
        out = self.folder(name, task_name)
        cmd = equivalent_command(name, task_name, o, d.out, d.scale)
        config = config_of(o, task_name)
        path = out / "result.json"
        earlier = None
        if path.exists() and not d.force:
            earlier = self._earlier(name, path, config)
            if not earlier.pop("_reanalyse", False):
                log.info(f"[{name}/{task_name}] already done: {path}")
                return earlier
        if d.force and out.exists():
            for p in out.glob("*"):
                if p.is_file():
                    p.unlink()
                else:
                    shutil.rmtree(p)
        log.info(f"[{name}/{task_name}] {cmd}")
        t0 = time.perf_counter()
        shared = {"power": self.power} if e.shares_power_runs else {}
        body = e.run(task, o, out, self.tasks.source(task.name), **shared)
        wall = time.perf_counter() - t0
        if "studies" in body and "divergence" not in body:  # what diverged
            body["divergence"] = divergence_of(body["studies"])
        result = {
            "experiment": name,
            "thesis_section": e.section,
            "task": task_name,
            "command": shlex.join(d.command),
            "equivalent_command": cmd,
            "config": config,
            **_seeds_and_machine(o, wall),
            "physics_steps_per_rollout": steps_per_rollout(task),
            **body,
        }
        if earlier is not None:
            # The studies it reused took their time in earlier runs: the wall
            # time is theirs plus this run's, and each earlier run is on record.
            result["wall_time_s"] = wall + float(earlier.get("wall_time_s", 0.0))
            result["earlier_runs"] = [
                *earlier.get("earlier_runs", []),
                {
                    k: earlier.get(k)
                    for k in ("command", "config", "device", "versions", "wall_time_s")
                },
            ]
        write_json(path, result)
        log.info(
            f"[{name}/{task_name}] {body['summary']}  "
            f"({wall:.1f} s, {body['rollouts']:,d} rollouts)"
        )
        return result
