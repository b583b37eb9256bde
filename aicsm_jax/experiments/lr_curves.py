"""5.2: the learning-rate model; PoWER's learning curves and eqs. (43), (34), (45).

PoWER runs from the demo on several task parameters; eq. (43) is fitted to the
eq. (41) curves, eqs. (34) and (45) to the eq. (44) curves (Figs. 18-20), and
the question of 5.2.2 is asked: are the eq. (44) curves of different task
parameters translations of one another?
"""

from __future__ import annotations

import dataclasses
from operator import itemgetter
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

from aicsm_jax import analysis, learning_rate
from aicsm_jax.experiments import stats
from aicsm_jax.experiments.common import (
    Experiment,
    ExperimentOptions,
    claim,
    comparison,
    fig_name,
    first_reaching,
    save_figure,
    spread_taus,
    staged_run,
    subplots,
)
from aicsm_jax.experiments.power_runs import power_runs

NAME, SECTION = "learning-rate", "5.2"
# 5.4: PoWER on tau0 converged after 6 (ball-in-a-cup) and 5 (basketball) updates.
THESIS = {"power_converged": {"ball_in_cup": 6, "basketball": 5}}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options(ExperimentOptions):
    seeds: int = 16  # independent PoWER runs per task parameter
    updates: int = 20  # PoWER updates per run
    rollouts: int = 10  # rollouts per update
    n_best: int | None = None  # importance sampler; None: power.default_n_best
    n_taus: int = 5  # task parameters spread over the range, tau0 among them


PRESETS = {
    "small": Options(seeds=2, updates=5, rollouts=4, n_taus=3),
    "budget": Options(seeds=16, updates=10, rollouts=10, n_taus=5),
    "full": Options(seeds=16, updates=20, rollouts=10, n_taus=5),
}


def power_taus(task, o: Options) -> np.ndarray:
    """The task parameters of 5.2: ``n_taus`` spread over the range."""
    return spread_taus(task, int(o.n_taus))


def plan(task, o: Options, n_taus: int | None = None) -> list:
    """Sequential batches: per update the exploratory rollouts, then the means."""
    N, S, U = int(o.rollouts), int(o.seeds), int(o.updates)
    T = n_taus or int(o.n_taus)
    return [(1, S * T), (U, S * T * N), (U, S * T)]


class TranslationFit(NamedTuple):
    """How well one learning curve, shifted, explains every task parameter's."""

    a_cv: float  # std / mean over tau of the fitted rate a (median over seeds)
    rms_individual: float  # RMS residual of the per-tau fits (reward units)
    rms_common: float  # RMS residual of one curve fitted to the shifted data
    ratio: float  # rms_common / rms_individual (1: the shifts explain it all)
    rel_range: float  # rms_common / the reward range (scale-free)


def translation_analysis(
    t: np.ndarray, J: np.ndarray, params: learning_rate.LRParams, shift_c: bool
) -> TranslationFit:
    """Are the curves J (S, T, n) translations of one another?

    Each curve's fitted model J = c - exp(-a (t - b)) is removed of its shift:
    t -> t - b (and J -> J - c with ``shift_c``, a vertical translation); one
    eq. (45) curve -exp(-a' t') is fitted to all shifted curves of a seed. If the
    curves are translations the common fit is as good as the individual ones
    (ratio near 1) and the rates agree (a_cv near 0).

    Args:
      t: (n,) policy updates.
      J: (S, T, n) eq. (44) rewards per seed, task parameter and update.
      params: fitted LRParams with leaves (S, T).
      shift_c: also remove the fitted asymptote c (eq. 34); False for eq. (45).
    """
    J = np.asarray(J, np.float32)
    S, T, n = J.shape
    a = np.asarray(params.a, float)
    b = np.asarray(params.b, float)
    c = np.asarray(params.c, float)
    model = learning_rate.LRConfig("exponential", fixed_c=None if shift_c else 0.0)
    fitted = np.asarray(
        jax.vmap(jax.vmap(lambda p: learning_rate.evaluate(model, p, jnp.asarray(t))))(
            params
        )
    )
    rms_ind = float(np.sqrt(np.mean((fitted - J) ** 2)))
    ts = (np.asarray(t, float)[None, None, :] - b[..., None]).reshape(S, T * n)
    js = (J - (c[..., None] if shift_c else 0.0)).reshape(S, T * n)
    common_cfg = learning_rate.eq45()
    mask = np.ones((S, T * n), bool)
    common = jax.vmap(lambda tt, jj, mm: learning_rate.fit(common_cfg, tt, jj, mm))(
        jnp.asarray(ts, jnp.float32), jnp.asarray(js, jnp.float32), jnp.asarray(mask)
    )
    pred = np.asarray(
        jax.vmap(lambda p, tt: learning_rate.evaluate(common_cfg, p, tt))(
            common, jnp.asarray(ts, jnp.float32)
        )
    )
    rms_common = float(np.sqrt(np.mean((pred - js) ** 2)))
    span = float(np.ptp(J)) or 1.0
    cv = np.std(a, axis=1) / np.maximum(np.abs(np.mean(a, axis=1)), 1e-12)
    return TranslationFit(
        a_cv=float(np.median(cv)),
        rms_individual=rms_ind,
        rms_common=rms_common,
        ratio=rms_common / max(rms_ind, 1e-12),
        rel_range=rms_common / span,
    )


# ---------------------------------------------------------------- computation
def compute(task, o: Options, out: Path, source: str | None = None, power=None) -> dict:
    """PoWER curves on the task parameters and the three models fitted to them
    (``source`` is unused: no learner study runs); the PoWER runs come from
    the driver's ``power`` (a ``PowerRunCache``) where it ran them already."""
    taus = power_taus(task, o)
    cur, rollouts = power_runs(task, taus, o, power)
    U = int(o.updates)
    t = np.arange(U + 1, dtype=np.float32)
    J41 = np.moveaxis(cur.reward_exp, 0, -1)  # (S, T, U+1)
    J44 = np.moveaxis(cur.reward_lin, 0, -1)
    i0 = int(np.argmin(np.abs(taus - task.tau0)))
    # eq. (43): d = the highest reward PoWER reached on tau0 (median over seeds).
    d_star = float(np.median(J41[:, i0].max(axis=-1)))
    cfg43 = learning_rate.LRConfig("logistic", fixed_c=1.0, fixed_d=max(d_star, 1e-6))
    cfg34, cfg45 = learning_rate.eq34(), learning_rate.eq45()
    mask = jnp.ones(U + 1, bool)

    def fit_all(cfg, J):
        f = jax.jit(
            jax.vmap(
                jax.vmap(lambda j: learning_rate.fit(cfg, jnp.asarray(t), j, mask))
            )
        )
        p = f(jnp.asarray(J, jnp.float32))
        pred = jax.vmap(
            jax.vmap(lambda q: learning_rate.evaluate(cfg, q, jnp.asarray(t)))
        )(p)
        return p, np.asarray(pred)

    p43, f43 = fit_all(cfg43, J41)
    p34, f34 = fit_all(cfg34, J44)
    p45, f45 = fit_all(cfg45, J44)
    return {
        "taus": taus,
        "t": t,
        "i0": i0,
        "J41": J41,
        "J44": J44,
        "success": np.moveaxis(cur.success, 0, -1),
        "d_star": d_star,
        "cfg": {"eq43": cfg43, "eq34": cfg34, "eq45": cfg45},
        "params": {"eq43": p43, "eq34": p34, "eq45": p45},
        "fitted": {"eq43": f43, "eq34": f34, "eq45": f45},
        "rollouts": rollouts,
        "divergence": {
            "power_runs": analysis.power_divergence_totals(cur, int(o.rollouts), taus)
        },
    }


# ------------------------------------------------------------------- analysis
def _r2(J, pred):
    ss_res = ((J - pred) ** 2).sum(-1)
    ss_tot = ((J - J.mean(-1, keepdims=True)) ** 2).sum(-1)
    return float(np.median(1.0 - ss_res / np.maximum(ss_tot, 1e-12)))


def _rel_spread(init, J):
    return float(
        np.median(init.std(axis=1) / np.maximum(np.ptp(J, axis=(1, 2)), 1e-12))
    )


def analyse(task, o: Options, c: dict) -> dict:
    """Fits, translation analysis, and PoWER's convergence on tau0."""
    t, J41, J44, i0 = c["t"], c["J41"], c["J44"], c["i0"]
    p, f = c["params"], c["fitted"]
    tr34 = translation_analysis(t, J44, p["eq34"], shift_c=True)
    tr45 = translation_analysis(t, J44, p["eq45"], shift_c=False)
    conv = first_reaching(J41[:, i0])  # (S,) PoWER on tau0 "converged"
    succ0 = c["success"][:, i0]  # (S, U+1)
    first_succ = np.where(succ0.any(-1), succ0.argmax(-1), np.inf)
    fs_ok = np.isfinite(first_succ)
    return {
        "taus": c["taus"],
        "tau0": task.tau0,
        "d_eq43": c["d_star"],
        "fit_eq43": {k: np.asarray(v) for k, v in p["eq43"]._asdict().items()},
        "fit_eq34": {k: np.asarray(v) for k, v in p["eq34"]._asdict().items()},
        "fit_eq45": {k: np.asarray(v) for k, v in p["eq45"]._asdict().items()},
        "r2_median": {
            "eq43": _r2(J41, f["eq43"]),
            "eq34": _r2(J44, f["eq34"]),
            "eq45": _r2(J44, f["eq45"]),
        },
        "translation_eq34": tr34._asdict(),
        "translation_eq45": tr45._asdict(),
        "curves_are_translations": bool(tr45.a_cv <= 0.25 and tr45.ratio <= 2.0),
        "power_tau0_converged_median": float(np.median(conv)),
        "power_tau0_converged_per_seed": conv,
        "power_tau0_first_success_median": float(np.median(first_succ))
        if fs_ok.all()
        else None,
        "power_tau0_success_pct": 100.0 * float(fs_ok.mean()),
        "reward_exp_mean": J41.mean(0),
        "reward_lin_mean": J44.mean(0),
    }


# -------------------------------------------------------------------- figures
def figures(task, o: Options, c: dict, n: dict, out: Path) -> dict:
    """Fig. 18 (eq. 43 fits) and Fig. 19 or 20 (eq. 34 fits, shifted curves)."""
    taus, t, J41, J44 = c["taus"], c["t"], c["J41"], c["J44"]
    cfg, p = c["cfg"], c["params"]
    T, U = len(taus), len(t) - 1
    tr34 = n["translation_eq34"]
    figs = {}
    colors = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, T))
    tf = np.linspace(0, U, 200, dtype=np.float32)
    fig, ax = subplots(figsize=(7, 4.2))
    for k in range(T):
        q = jax.tree.map(lambda x, k=k: x[0, k], p["eq43"])
        ax.plot(t, J41[0, k], "o", color=colors[k], ms=4)
        ax.plot(
            tf,
            learning_rate.evaluate(cfg["eq43"], q, tf),
            color=colors[k],
            label=f"tau = {taus[k]:g} {task.units}",
        )
    ax.set_xlabel("policy updates")
    ax.set_ylabel("reward, eq. (41)")
    ax.set_title(
        f"Fig. 18: logistic model eq. (43), d = {c['d_star']:.2f} ({task.name}, seed 0)"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["Fig. 18"] = save_figure(fig, out / "fig18_logistic.png")
    fig, (ax1, ax2) = subplots(1, 2, figsize=(11, 4.2))
    for k in range(T):
        q = jax.tree.map(lambda x, k=k: x[0, k], p["eq34"])
        ax1.plot(t, J44[0, k], "o", color=colors[k], ms=4)
        ax1.plot(
            tf,
            learning_rate.evaluate(cfg["eq34"], q, tf),
            color=colors[k],
            label=f"tau = {taus[k]:g} {task.units}",
        )
        ax2.plot(
            t - float(q.b), J44[0, k] - float(q.c), "o-", color=colors[k], ms=3, lw=0.8
        )
    ax1.set_xlabel("policy updates")
    ax1.set_ylabel("reward, eq. (44)")
    ax1.set_title("eq. (34) fits per task parameter")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_xlabel("policy updates - b (fitted shift)")
    ax2.set_ylabel("reward - c (fitted asymptote)")
    ax2.set_title(
        f"shifted: CV(a) {tr34['a_cv']:.2f}, common/individual RMS {tr34['ratio']:.2f}"
    )
    ax2.grid(alpha=0.3)
    fig_no = "Fig. 20" if task.name == "basketball" else "Fig. 19"
    fig.suptitle(f"{fig_no}: learning-rate model for {task.name} (seed 0)")
    figs[fig_no] = save_figure(fig, out / fig_name(fig_no, "exponential"))
    return figs


# --------------------------------------------------------------------- claims
def claims(task, o: Options, c: dict, n: dict) -> tuple[list, list, str]:
    """PoWER's convergence vs the thesis; translations; the reward forms."""
    conv = np.asarray(n["power_tau0_converged_per_seed"], float)
    th_conv = THESIS["power_converged"].get(task.name)
    comps = [
        comparison(
            "PoWER on tau0: updates until 95 % of its eq. (41) reward gain",
            th_conv,
            float(np.median(conv)),
            stats.bootstrap_ci(conv, np.median),
            "updates",
            "lower",
        ),
    ]
    tr34, tr45 = n["translation_eq34"], n["translation_eq45"]
    J41, J44 = c["J41"], c["J44"]
    s41, s44 = _rel_spread(J41[:, :, 0], J41), _rel_spread(J44[:, :, 0], J44)
    translations = n["curves_are_translations"]
    cls = [
        claim(
            "eq. (44) learning curves of different task parameters are translations "
            "of one another (5.2.2)",
            translations,
            f"eq. (45) fits: rate a varies by CV {tr45['a_cv']:.2f} over tau; one "
            f"curve fitted to all curves shifted by their b has {tr45['ratio']:.2f}x "
            f"the RMS residual of the individual fits "
            f"({100 * tr45['rel_range']:.1f} % of the reward range); with eq. (34) "
            f"(shift in t and J): CV {tr34['a_cv']:.2f}, ratio {tr34['ratio']:.2f}",
        ),
        claim(
            "with the same initial policy the eq. (41) rewards hardly separate the "
            "task parameters, the eq. (44) rewards do (5.2.1-5.2.2)",
            bool(s44 > s41),
            f"spread of the initial reward over tau relative to its range: eq. (41) "
            f"{s41:.3f}, eq. (44) {s44:.3f}",
        ),
    ]
    summary = (
        f"PoWER on tau0 made 95 % of its gain after {np.median(conv):g} updates "
        f"(thesis {th_conv}); eq. (45) rate CV over tau {tr45['a_cv']:.2f}, "
        f"shifted-common/individual RMS {tr45['ratio']:.2f} -> translations: "
        f"{translations}"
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
)
