"""Learner studies inside the experiments: config, run or reuse, summaries."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

import aicsm_jax.logs  # noqa: F401 - the package's default handler
from aicsm_jax import analysis
from aicsm_jax import study as study_mod
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    INIT_UPDATES,
    ExperimentError,
    task_kwargs,
)
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.power import default_n_best
from aicsm_jax.spec import canonical

log = logging.getLogger(__name__)

# The study arrays an experiment reads (the first seeds and updates of a
# reused longer study are cut to the shorter one's).
HIST_KEYS = (
    "sp_exp",
    "sp_lin",
    "success_rate",
    "reward_exp",
    "reward_lin",
    "task",
    "eisp",
    "lr_params",
    "rollouts",
    "diverged_power",
    "diverged_eval",
)


def init_updates(o, task_name: str) -> int:
    """PoWER updates on tau0 before the loop: the option, else the task's."""
    return int(o.init_updates or INIT_UPDATES.get(task_name, 6))


def learner_config(o, task_name: str, **kw) -> LearnerConfig:
    """The learner of an experiment's options, with ``kw`` on top."""
    base = {
        "n_init_updates": init_updates(o, task_name),
        "n_rollouts": int(o.rollouts),
        "n_best": int(
            o.n_best
            if getattr(o, "n_best", None) is not None
            else default_n_best(o.rollouts)
        ),
        "gp_steps": int(o.gp_steps),
        "gp_restarts": int(o.gp_restarts),
    }
    base.update(kw)
    preset = getattr(o, "preset", None)
    if preset is None:
        cfg = LearnerConfig(**base)
    else:
        cfg = LearnerConfig.preset(preset, task_name, **base)
    cfg.validate()
    return cfg


def default_chunk(n_updates: int) -> int:
    """Updates per checkpoint: a divisor of the budget in 5..10 (one compiled
    chunk, resumable after a time limit), else the whole budget."""
    if n_updates <= 10:
        return n_updates
    for d in range(10, 4, -1):
        if n_updates % d == 0:
            return d
    return n_updates


def make_spec(task_name: str, cfg: LearnerConfig, o, n_seeds=None, source=None):
    """The ``StudySpec`` of a learner under an experiment's options.

    Args:
      source: what the spec names for the task, where it is not ``task_name``:
        the factory that made a user task (``TaskCache.source``), so that a
        resumed study rebuilds it.
    """
    task_name = source or task_name
    return study_mod.StudySpec(
        task=task_name,
        learner=cfg,
        n_seeds=int(n_seeds or o.seeds),
        seed=int(o.seed),
        chunk=int(getattr(o, "chunk", None) or default_chunk(cfg.n_updates)),
        task_kwargs=task_kwargs(task_name, o),
        batch_mode=o.batch_mode,
    )


def study_plan(n_seeds: int, n_grid: int, n_rollouts: int, n_updates: int) -> list:
    """Sequential batches of a study: the demo on tau_eval once, then per update
    the PoWER rollouts and the CSM on tau_eval (``learners.core.Learner._step``)."""
    S, K, N = n_seeds, n_grid, n_rollouts
    return [(1, S * K), (n_updates, S * N), (n_updates, S * K)]


def _spec_key(spec_json: dict, drop_updates: bool = False) -> dict:
    d = canonical(spec_json)
    d.pop("n_seeds", None)
    d.pop("chunk", None)
    if drop_updates:
        d["learner"] = dict(d["learner"])
        d["learner"].pop("n_updates", None)
    return d


def run_or_load(
    spec: study_mod.StudySpec,
    out_dir: Path,
    reuse: list[Path] = (),
    allow_longer: bool = False,
) -> dict:
    """Runs a study, resumes it, or loads it (or the first seeds of a reusable one).

    A folder in ``reuse`` whose finished study has the same spec (apart from the
    seed count and chunk) and at least as many seeds gives the answer without
    running: seed i's key does not depend on the seed count. With
    ``allow_longer`` a study with a larger budget of updates is reused too (its
    first ``n_updates`` updates are the shorter run's: the budget only sizes
    the masked database).
    """
    want = _spec_key(spec.to_json(), allow_longer)
    n_upd = spec.learner.n_updates
    for r in reuse:
        try:
            meta = study_mod.load_config(r)
        except study_mod.ResultsError:
            continue
        have = meta["spec"]["learner"]["n_updates"]
        if (
            meta.get("complete")
            and _spec_key(meta["spec"], allow_longer) == want
            and meta["spec"]["n_seeds"] >= spec.n_seeds
            and (have == n_upd or (allow_longer and have >= n_upd))
        ):
            res = study_mod.load_results(r)
            log.info(f"reusing seeds 0..{spec.n_seeds - 1}, updates 1..{n_upd} of {r}")
            out = {k: res[k][: spec.n_seeds, :n_upd] for k in HIST_KEYS}
            out["meta"], out["tau_values"] = res["meta"], res["tau_values"]
            out["divergence_recorded"] = res["divergence_recorded"]
            out["reused_from"] = str(r)
            return out
    if (out_dir / "config.json").exists():
        meta = study_mod.load_config(out_dir)
        same = canonical(meta["spec"]) == canonical(spec.to_json())
        if not same:
            raise ExperimentError(
                f"{out_dir} holds a study with other settings; remove it, pass "
                "--force, or choose another --out"
            )
        if not meta.get("complete"):
            study_mod.run_study(spec, out_dir, resume=True)
    else:
        study_mod.run_study(spec, out_dir)
    return study_mod.load_results(out_dir)


def divergence_of(folders: dict) -> dict:
    """Per study ({name: folder}), its diverged rollouts in total
    (``analysis.divergence_totals``; None where they were not recorded)."""
    out = {}
    for name, folder in folders.items():
        res = study_mod.load_results(folder, allow_incomplete=True)
        n_rollouts = res["meta"]["spec"]["learner"]["n_rollouts"]
        out[name] = analysis.divergence_totals(res, n_rollouts)
    return out


def rollouts_of(hist: dict) -> int:
    """Rollouts a study's seeds made (its last cumulative count, summed)."""
    return int(np.asarray(hist["rollouts"])[:, -1].sum())


def censor(first: np.ndarray, n_updates: int) -> np.ndarray:
    """Updates to success with "never" counted as the budget + 1."""
    return np.where(np.isfinite(first), first, n_updates + 1.0)


def success_stats(first: np.ndarray, n_updates: int) -> dict:
    """Updates-to-success summary over seeds (inf = never within the budget).

    ``median`` and its bootstrap interval count "never" as the budget + 1 and
    report it as None (``stats.km_median`` reads the same seeds as censored).
    """
    ok = np.isfinite(first)
    cens = censor(first, n_updates)
    med = float(np.median(cens))
    lo, hi = stats.bootstrap_ci(cens, np.median)
    q1, q3 = np.quantile(cens, [0.25, 0.75])

    def cap(v):
        return None if v > n_updates else float(v)

    return {
        "n_seeds": int(first.size),
        "succeeded_pct": 100.0 * float(ok.mean()),
        "median": cap(med),
        "median_ci": [cap(lo), cap(hi)],
        "iqr": [cap(q1), cap(q3)],
        "mean_of_successful": float(first[ok].mean()) if ok.any() else None,
        "min": float(first.min()) if ok.any() else None,
        "censored_at": n_updates + 1,
    }
