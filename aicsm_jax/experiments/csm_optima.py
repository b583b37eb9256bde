"""5.1.1: CSMs learned from PoWER optima; GPDMP-3 vs RBF-3 vs RBF-6 (Figs. 11-13).

PoWER runs from the demo on six task parameters; the best mean policy of each
run is its optimum. Three CSMs are fitted on them (the squared dot-product
kernel on 3 optima, the RBF kernel on 3 and on 6) and evaluated on every task
parameter of the grid; the average eq. (41) reward is the thesis's number.
"""

from __future__ import annotations

import dataclasses
from operator import itemgetter
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import analysis, csm
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    Experiment,
    ExperimentOptions,
    claim,
    comparison,
    fig_name,
    save_figure,
    scaled_taus,
    staged_run,
    subplots,
)
from aicsm_jax.experiments.power_runs import power_runs
from aicsm_jax.study import seed_keys

NAME, SECTION = "csm-optima", "5.1.1"
THESIS = {"ball_in_cup": {"gpdmp3": 0.615, "rbf3": 0.405, "rbf6": 0.475}}
# Section 5.1.1's task parameters for the string length (29..43 cm).
CSM_TAUS = (30.0, 32.0, 35.0, 37.0, 39.0, 41.0)
CSM_TAUS3 = (30.0, 35.0, 41.0)
# Names of the DMPs whose weights Figs. 12-13 show.
DMP_NAMES = {"ball_in_cup": ("x", "z"), "basketball": ("A2", "A4", "A6")}
CSMS = ("gpdmp3", "rbf3", "rbf6")
LABELS = {
    "gpdmp3": "GPDMP, 3 samples",
    "rbf3": "RBF, 3 samples",
    "rbf6": "RBF, 6 samples",
}
COLORS = {"gpdmp3": "tab:blue", "rbf3": "tab:orange", "rbf6": "tab:green"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 16  # independent PoWER runs per task parameter
    updates: int = 20  # PoWER updates per run
    rollouts: int = 10  # rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    fit_csm_hyper: bool = False  # fit the CSM GP's hyper-parameters by evidence


PRESETS = {
    "small": Options(seeds=2, updates=4, rollouts=4),
    "budget": Options(seeds=16, updates=10, rollouts=10),
    "full": Options(seeds=16, updates=20, rollouts=10),
}


def power_taus(task, o: Options) -> np.ndarray:
    """The six task parameters of 5.1.1 on this task's grid."""
    return scaled_taus(task, CSM_TAUS)


def plan(task, o: Options, n_taus: int | None = None) -> list:
    """Sequential batches: PoWER on ``n_taus`` (default 6), then the 3 CSMs."""
    K, N, S, U = len(task.tau_values), int(o.rollouts), int(o.seeds), int(o.updates)
    T = n_taus or 6
    return [(1, S * T), (U, S * T * N), (U, S * T), (1, S * 3 * K)]


# ---------------------------------------------------------------- computation
def compute(task, o: Options, out: Path, source: str | None = None, power=None) -> dict:
    """The optima of PoWER and the three CSMs' rewards on the task grid
    (``source`` is unused: no learner study runs); the PoWER runs come from
    the driver's ``power`` (a ``PowerRunCache``) where it ran them already."""
    taus6 = power_taus(task, o)
    taus3 = scaled_taus(task, CSM_TAUS3)
    if len(set(taus6.tolist())) != 6:
        raise ValueError(f"the task grid is too coarse for 6 optima: {taus6}")
    cur, rollouts = power_runs(task, taus6, o, power)
    S, P = int(o.seeds), task.n_params
    # The optimum of (seed, tau): the best mean policy PoWER visited (eq. 41).
    best_t = np.argmax(cur.reward_exp, axis=0)  # (S, 6)
    opt = np.take_along_axis(cur.theta, best_t[None, ..., None], axis=0)[0]  # (S,6,P)
    in3 = np.isin(taus6, taus3)

    grid = jnp.asarray(task.tau_values, jnp.float32)
    fine = jnp.linspace(task.tau_low, task.tau_high, 141, dtype=jnp.float32)
    masks = (in3, in3, np.ones(6, bool))
    cfgs = [
        csm.CSMConfig(
            tau_low=task.tau_low,
            tau_high=task.tau_high,
            kernel=k,
            selection="all",
            capacity=6,
            fit_hyper=bool(o.fit_csm_hyper),
        )
        for k in ("gpdmp", "rbf", "rbf")
    ]

    def predict_all(key, thetas):  # thetas (6, P) -> ((3, K, P), (3, G, P))
        out_k, out_f = [], []
        for cfg, m in zip(cfgs, masks, strict=True):
            valid = jnp.asarray(m)
            db = csm.Database(
                taus=jnp.asarray(taus6)[:, None],
                thetas=thetas,
                valid=valid,
                stamp=jnp.where(valid, jnp.arange(6), -1).astype(jnp.int32),
                count=jnp.sum(valid).astype(jnp.int32),
            )
            model = csm.fit(key, cfg, db)
            pred = jax.vmap(lambda t, c=cfg, mo=model: csm.predict(c, mo, t[None]))
            out_k.append(pred(grid))
            out_f.append(pred(fine))
        return jnp.stack(out_k), jnp.stack(out_f)

    @jax.jit
    def evaluate_csms(keys, opt):
        th_k, th_f = jax.vmap(predict_all)(keys, opt)  # (S, 3, K, P), (S, 3, G, P)
        K = grid.shape[0]
        res = task.evaluate(th_k.reshape(-1, P), jnp.tile(grid, S * 3))
        return res._replace(
            **{f: getattr(res, f).reshape(S, 3, K) for f in res._fields}
        ), th_f

    res, th_f = evaluate_csms(seed_keys(int(o.seed) + 1, S), jnp.asarray(opt))
    return {
        "taus6": taus6,
        "taus3": taus3,
        "in3": in3,
        "opt": opt,
        "opt_reward": np.take_along_axis(cur.reward_exp, best_t[None], axis=0)[0],
        "opt_success": np.take_along_axis(cur.success, best_t[None], axis=0)[0],
        "r_exp": np.asarray(res.reward_exp),  # (S, 3, K)
        "success": np.asarray(res.success),
        "fine": np.asarray(fine),
        "th_fine": np.asarray(th_f),
        "rollouts": rollouts + S * 3 * len(task.tau_values),
        "divergence": {
            "power_runs": analysis.power_divergence_totals(cur, int(o.rollouts), taus6)
        },
    }


# ------------------------------------------------------------------- analysis
def analyse(task, o: Options, c: dict) -> dict:
    """Average reward per CSM with bootstrap intervals, and what Figs. 12-13 show."""
    avg = c["r_exp"].mean(axis=2)  # (S, 3) eq. (41) averaged over tau_eval
    succ = c["success"].mean(axis=2)
    opt, P = c["opt"], task.n_params
    # Figs. 12-13: per DMP the weight whose optima vary most over tau (seed 0).
    dmp_names = DMP_NAMES.get(task.name, ("1", "2"))
    per = P // len(dmp_names)
    weights = [
        int(d * per + np.argmax(np.std(opt[0, :, d * per : (d + 1) * per], axis=0)))
        for d in range(min(2, len(dmp_names)))
    ]
    return {
        "taus": c["taus6"],
        "taus3": c["taus3"],
        "avg_reward": {nm: float(avg[:, i].mean()) for i, nm in enumerate(CSMS)},
        "avg_reward_ci": {
            nm: stats.bootstrap_ci(avg[:, i], np.mean) for i, nm in enumerate(CSMS)
        },
        "avg_reward_per_seed": {nm: avg[:, i] for i, nm in enumerate(CSMS)},
        "success_pct": {
            nm: 100 * float(succ[:, i].mean()) for i, nm in enumerate(CSMS)
        },
        "reward_per_tau_mean": {
            nm: c["r_exp"][:, i].mean(0) for i, nm in enumerate(CSMS)
        },
        "optimum_reward_mean": c["opt_reward"].mean(0),
        "optimum_success_pct": 100 * float(c["opt_success"].mean()),
        "weights_plotted": weights,
    }


# -------------------------------------------------------------------- figures
def figures(task, o: Options, c: dict, n: dict, out: Path) -> dict:
    """Fig. 11 (reward per tau of each CSM) and Figs. 12-13 (one weight each)."""
    figs = {}
    r_exp, S = c["r_exp"], c["r_exp"].shape[0]
    fig, ax = subplots(figsize=(7, 4.2))
    taus_np = np.asarray(task.tau_values)
    for i, nm in enumerate(CSMS):
        m, s = r_exp[:, i].mean(0), r_exp[:, i].std(0)
        ax.plot(
            taus_np,
            m,
            "o-",
            color=COLORS[nm],
            label=f"{LABELS[nm]} (mean {n['avg_reward'][nm]:.3f})",
        )
        ax.fill_between(taus_np, m - s, m + s, color=COLORS[nm], alpha=0.15, lw=0)
    for t in c["taus6"]:
        ax.axvline(t, color="0.8", lw=0.8, zorder=0)
    ax.set_xlabel(f"task parameter tau ({task.units})")
    ax.set_ylabel("reward, eq. (41)")
    ax.set_title(
        f"Fig. 11: skill performance of CSMs ({task.name}, {S} seeds, +-1 std)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["Fig. 11"] = save_figure(fig, out / "fig11_csm_reward.png")
    per = task.n_params // len(DMP_NAMES.get(task.name, ("1", "2")))
    dmp_names = DMP_NAMES.get(task.name, ("1", "2"))
    opt, in3, taus6 = c["opt"], c["in3"], c["taus6"]
    fig_nos = ("Fig. 12", "Fig. 13")  # the first two DMPs' weights
    for fig_no, w, dn in zip(fig_nos, n["weights_plotted"], dmp_names, strict=False):
        fig, ax = subplots(figsize=(7, 4.2))
        for i, nm in enumerate(CSMS):
            ax.plot(
                c["fine"], c["th_fine"][0, i, :, w], color=COLORS[nm], label=LABELS[nm]
            )
        ax.plot(taus6, opt[0, :, w], "ks", mfc="none", label="optima (6)")
        ax.plot(
            taus6[in3],
            opt[0, in3, w],
            "k*",
            ms=10,
            label="optima used by the 3-sample CSMs",
        )
        ax.set_xlabel(f"task parameter tau ({task.units})")
        ax.set_ylabel(f"DMP {dn} weight {w % per}")
        ax.set_title(f"{fig_no}: CSM of DMP {dn}, weight {w % per} (seed 0)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        figs[fig_no] = save_figure(fig, out / fig_name(fig_no, "csm_weight"))
    return figs


# --------------------------------------------------------------------- claims
def claims(task, o: Options, c: dict, n: dict) -> tuple[list, list, str]:
    """The thesis-vs-ours rows, the claim of Fig. 11 and the summary line."""
    mean_avg, ci = n["avg_reward"], n["avg_reward_ci"]
    thesis = THESIS.get(task.name, {})
    comps = [
        comparison(
            f"average reward eq. (41) over tau_eval, {LABELS[nm]}",
            thesis.get(nm),
            mean_avg[nm],
            ci[nm],
            better="higher",
        )
        for nm in CSMS
    ]
    order_ok = bool(mean_avg["gpdmp3"] > mean_avg["rbf6"] > mean_avg["rbf3"])
    if np.ptp(list(mean_avg.values())) < 1e-6:
        order_ok = None  # all equal (e.g. no reward anywhere): undecided
    avg = np.stack([n["avg_reward_per_seed"][nm] for nm in CSMS], axis=1)
    wins = float(np.mean((avg[:, 0] > avg[:, 2]) & (avg[:, 2] > avg[:, 1])))
    cls = [
        claim(
            "GPDMP from 3 optima beats RBF from 6, which beats RBF from 3 (Fig. 11)",
            order_ok,
            f"means {mean_avg['gpdmp3']:.3f} / {mean_avg['rbf6']:.3f} / "
            f"{mean_avg['rbf3']:.3f}; the order holds in {100 * wins:.0f} % of seeds",
        )
    ]
    summary = (
        f"CSM average reward (eq. 41): GPDMP-3 {mean_avg['gpdmp3']:.3f}, "
        f"RBF-3 {mean_avg['rbf3']:.3f}, RBF-6 {mean_avg['rbf6']:.3f} "
        "(thesis 0.615 / 0.405 / 0.475)"
    )
    return comps, cls, summary


EXPERIMENT = Experiment(
    name=NAME,
    section=SECTION,
    options=Options,
    presets=PRESETS,
    thesis=THESIS,
    plan=plan,
    run=staged_run(compute, analyse, figures, claims, itemgetter("rollouts")),
    shares_power_runs=True,
    first_task_only=True,
)
