"""5.3: the reward model; eq. (37) per task parameter, eq. (38) for the next one.

Everything comes from the history of an active study: the CSM's rewards on
tau_eval after ``n_before`` updates (a block boundary), the learning-rate model
in force, the task the learner practised next and the rewards after that
block. The active study of ``active-vs-random`` is reused when its settings
match (no rollouts), else a short one is run (Fig. 21).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import acquisition, gp, learning_rate
from aicsm_jax.experiments.common import (
    Experiment,
    ExperimentOptions,
    claim,
    grid_index,
    save_figure,
    staged_run,
    subplots,
)
from aicsm_jax.experiments.studies import (
    init_updates,
    learner_config,
    make_spec,
    rollouts_of,
    run_or_load,
    study_plan,
)
from aicsm_jax.io import path_component
from aicsm_jax.learners import Learner
from aicsm_jax.learners import LearnerConfig as _LearnerConfig
from aicsm_jax.study import seed_keys

_LEARNER = _LearnerConfig()  # the learners' defaults

NAME, SECTION = "reward-model", "5.3"
THESIS: dict = {}  # 5.3 gives a figure, no number


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 128  # seeds of the active study read
    init_updates: int | None = None  # PoWER updates on tau0 (default 6 / 5)
    delta: int = 2  # PoWER updates per selected task (Delta)
    blocks: int = 4  # task blocks of Algorithm 2 before the snapshot
    rollouts: int = 10  # PoWER rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    gp_steps: int = _LEARNER.gp_steps  # Adam steps per reward-GP fit
    gp_restarts: int = _LEARNER.gp_restarts  # restarts per reward-GP fit


PRESETS = {
    "small": Options(
        seeds=2, init_updates=3, delta=2, blocks=1, rollouts=4, gp_steps=10
    ),
    "budget": Options(seeds=128, delta=2, blocks=4, rollouts=10),
    "full": Options(seeds=128, delta=2, blocks=4, rollouts=10),
}


def n_updates(task, o: Options) -> int:
    """Updates of the active study read: the snapshot's and one more block."""
    return init_updates(o, task.name) + int(o.delta) * (int(o.blocks) + 1)


def plan(task, o: Options) -> list:
    """Sequential batches of the active study (none if it is reused)."""
    return study_plan(
        int(o.seeds), len(task.tau_values), int(o.rollouts), n_updates(task, o)
    )


# ---------------------------------------------------------------- computation
def compute(task, o: Options, out: Path, source: str | None = None) -> dict:
    """The active study's snapshot and the reward model refitted on it."""
    delta = int(o.delta)
    cfg = learner_config(o, task.name, learner="active", delta=delta)
    n_before = cfg.n_init_updates + delta * int(o.blocks)
    cfg = cfg.replace(n_updates=n_before + delta)
    if cfg.lr_model != "exponential":
        raise ValueError("reward-model reads eq. (34) parameters from the history")
    lrn = Learner(task, cfg)  # its GP, learning-rate and EISP settings
    S = int(o.seeds)
    avr = out.parent.parent / "active-vs-random" / path_component(task.name)
    reuse = [avr / "active"]
    spec = make_spec(task.name, cfg, o, source=source)
    hist = run_or_load(spec, out / "study", reuse, True)
    u = n_before  # first update of the next block (0-based)
    r_now = np.asarray(hist["reward_lin"])[:, u - 1]  # (S, K)
    lrp = np.asarray(hist["lr_params"])[:, u - 1]  # (S, 3): a, b, c in force
    lr_now = learning_rate.LRParams(
        a=jnp.asarray(lrp[:, 0]),
        b=jnp.asarray(lrp[:, 1]),
        c=jnp.asarray(lrp[:, 2]),
        d=jnp.zeros(S),
    )
    lo, hi = task.tau_low, task.tau_high
    taus = lrn.tau_eval
    fine = jnp.linspace(lo, hi, 141, dtype=jnp.float32)

    def scale(x):  # the learner's GP inputs: tau mapped to [-1, 1]
        return (2.0 * (x - lo) / (hi - lo) - 1.0)[:, None]

    def analyse_one(key, r, lr):
        y = r[:, None]
        mask = jnp.ones(taus.shape[0], bool)
        params = gp.fit(key, lrn.reward_gp, scale(taus), y, mask)  # line 8
        post = gp.posterior(lrn.reward_gp, params, scale(taus), y, mask)
        mu, var = gp.predict_batch(lrn.reward_gp, post, scale(taus))
        mu_f, var_f = gp.predict_batch(lrn.reward_gp, post, scale(fine))
        dr = acquisition.predicted_improvement(lrn.eisp_cfg, lrn.lr_cfg, lr, mu[:, 0])
        dr_f = acquisition.predicted_improvement(
            lrn.eisp_cfg, lrn.lr_cfg, lr, mu_f[:, 0]
        )
        eisp = acquisition.eisp_learning_rate(
            lrn.eisp_cfg, lrn.lr_cfg, lr, taus[:, None], mu[:, 0], lo, hi
        )
        return {
            "y": y[:, 0],
            "mu": mu[:, 0],
            "sd": jnp.sqrt(var),
            "mu_f": mu_f[:, 0],
            "sd_f": jnp.sqrt(var_f),
            "dr": dr,
            "dr_f": dr_f,
            "eisp": eisp,
        }

    an = jax.jit(jax.vmap(analyse_one))(
        seed_keys(int(o.seed) + 7, S), jnp.asarray(r_now), lr_now
    )
    return {
        "cfg": cfg,
        "n_before": n_before,
        "hist": hist,
        "an": {k: np.asarray(v) for k, v in an.items()},
        "lrp": lrp,
        "practised": np.asarray(hist["task"])[:, u],  # the learner's own choice
        "learner_eisp": np.asarray(hist["eisp"])[:, u],
        "after": np.asarray(hist["reward_lin"])[:, u + delta - 1],  # (S, K)
        "taus": np.asarray(taus),
        "fine": np.asarray(fine),
        "study": hist.get("reused_from", str(out / "study")),
    }


def eq38(cfg, mu, dr, tau_c, taus, grid):
    """eq. (38): the rewards on ``grid`` predicted if tau_c is practised.

    ``dr`` is eq. (37) on ``taus``; with ``eisp_variant="as_written"`` the gain
    at each tau is Delta R(tau), with ``"candidate"`` Delta R(tau_c).
    """
    w = acquisition.distance_weight(cfg.c_d, np.asarray(grid)[:, None], tau_c, np)
    c = int(np.argmin(np.abs(taus - tau_c)))
    gain = dr if cfg.eisp_variant == "as_written" else dr[c]
    return mu + gain * w


# ------------------------------------------------------------------- analysis
def analyse(task, o: Options, c: dict) -> dict:
    """How well eq. (38) predicted the rewards after the block."""
    an, taus, after, practised = c["an"], c["taus"], c["after"], c["practised"]
    S = after.shape[0]
    pred = np.stack(
        [
            eq38(c["cfg"], an["mu"][s], an["dr"][s], practised[s], taus, taus)
            for s in range(S)
        ]
    )
    k_pr = grid_index(task, practised)
    gain_pred = an["dr"][np.arange(S), k_pr]
    gain_obs = after[np.arange(S), k_pr] - an["y"][np.arange(S), k_pr]
    chosen = np.argmax(an["eisp"], axis=1)  # our refit of line 8 (another key)
    return {
        "updates_before": c["n_before"],
        "taus": taus,
        "observed": an["y"],
        "gp_mean": an["mu"],
        "gp_std": an["sd"],
        "delta_r": an["dr"],
        "eisp": an["eisp"],
        "chosen_tau": taus[chosen],
        "practised_tau": practised,
        "learner_eisp": c["learner_eisp"],
        "our_choice_matches_learner_pct": 100
        * float(np.mean(taus[chosen] == practised)),
        "rmse_eq38_prediction": float(np.sqrt(np.mean((pred - after) ** 2))),
        "rmse_no_change": float(np.sqrt(np.mean((an["y"] - after) ** 2))),
        "gain_predicted_mean": float(gain_pred.mean()),
        "gain_observed_mean": float(gain_obs.mean()),
        "lr_params": c["lrp"],
        "study": c["study"],
    }


# -------------------------------------------------------------------- figures
def figures(task, o: Options, c: dict, n: dict, out: Path) -> dict:
    """Fig. 21 (seed 0), with the learner's own choice and EISP values."""
    an, taus_np, fine_np = c["an"], c["taus"], c["fine"]
    s, cfg = 0, c["cfg"]
    c0 = int(grid_index(task, c["practised"])[s])
    tau_c = taus_np[c0]
    pred_f = eq38(cfg, an["mu_f"][s], an["dr_f"][s], tau_c, fine_np, fine_np)
    if cfg.eisp_variant != "as_written":  # the gain of the candidate on the grid
        w_f = acquisition.distance_weight(cfg.c_d, fine_np[:, None], tau_c, np)
        pred_f = an["mu_f"][s] + an["dr"][s, c0] * w_f
    fig, (ax, axe) = subplots(
        2, 1, figsize=(7, 6), sharex=True, height_ratios=[3, 1]
    )
    ax.plot(taus_np, an["y"][s], "b*", ms=9, label="observed rewards of the CSM")
    ax.plot(fine_np, an["mu_f"][s], "b-", label="reward model R(tau) (GP)")
    ax.fill_between(
        fine_np,
        an["mu_f"][s] - 2 * an["sd_f"][s],
        an["mu_f"][s] + 2 * an["sd_f"][s],
        color="b",
        alpha=0.1,
        lw=0,
    )
    ax.plot(
        taus_np,
        an["mu"][s] + an["dr"][s],
        "r*",
        ms=9,
        label=f"R + Delta R, eq. (37), Delta = {cfg.delta}",
    )
    ax.plot(fine_np, pred_f, "r-", label=f"eq. (38) if tau_c = {tau_c:g} is practised")
    ax.plot(
        [tau_c],
        [an["mu"][s, c0] + an["dr"][s, c0]],
        "*",
        color="gold",
        ms=16,
        mec="k",
        label="next task (the learner's max EISP)",
    )
    ax.set_ylabel("reward, eq. (44)")
    ax.set_title(
        f"Fig. 21: reward model after {c['n_before']} policy updates "
        f"({task.name}, seed 0)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    axe.bar(
        taus_np,
        c["learner_eisp"][s],
        width=0.8 * float(np.diff(taus_np).mean()),
        color="0.5",
    )
    axe.set_xlabel(f"task parameter tau ({task.units})")
    axe.set_ylabel("EISP, eq. (39)")
    axe.grid(alpha=0.3)
    return {"Fig. 21": save_figure(fig, out / "fig21_reward_model.png")}


# --------------------------------------------------------------------- claims
def claims(task, o: Options, c: dict, n: dict) -> tuple[list, list, str]:
    """Does eq. (38) predict better than "no change"? And the summary line."""
    S, delta = len(n["practised_tau"]), c["cfg"].delta
    rmse_pred, rmse_same = n["rmse_eq38_prediction"], n["rmse_no_change"]
    cls = [
        claim(
            f"the reward model with the learning-rate model predicts the rewards "
            f"after Delta = {delta} more updates (5.3)",
            bool(rmse_pred < rmse_same),
            f"RMS error of the eq. (38) prediction {rmse_pred:.4g} vs {rmse_same:.4g} "
            f"for 'no change'; predicted gain at the practised task "
            f"{n['gain_predicted_mean']:.4g} vs observed "
            f"{n['gain_observed_mean']:.4g} (mean over {S} seeds)",
        )
    ]
    tau_c = n["taus"][grid_index(task, n["practised_tau"][:1])[0]]
    summary = (
        f"after {c['n_before']} updates: eq. (38) prediction RMS {rmse_pred:.4g} vs "
        f"no-change {rmse_same:.4g}; next task tau = {tau_c:g} (seed 0)"
    )
    return [], cls, summary


def _rollouts(c: dict) -> int:
    return rollouts_of(c["hist"])


def _studies(c: dict, out: Path) -> dict:
    return {"study": c["study"]}


EXPERIMENT = Experiment(
    name=NAME,
    section=SECTION,
    options=Options,
    presets=PRESETS,
    thesis=THESIS,
    plan=plan,
    run=staged_run(compute, analyse, figures, claims, _rollouts, _studies),
    first_task_only=True,
)
