"""Ball-in-a-cup's readings of eq. (41)'s d, judged by criteria fixed in advance.

docs/thesis_ambiguities.md ("which d") states the criteria; this script
measures them. For each reward form (``BallInCup(reward_form=...)``):

* phase A: PoWER at tau0 from the demonstration, ``--tau0-updates`` updates;
  each seed's final mean policy is its "tau0 policy";
* phase B: PoWER for ``--updates`` updates at every string length, from
  (a) the demonstration and (b) the seed's tau0 policy.

K1: a cell (string length, start) passes when at least 75 % of the seeds
improved the form's eq. (44) reward of the mean policy by >= 0.5 or succeed at
the last update. K2: at each string length every success scores above every
failure (over the mean policies of all updates). K3 is checked on the MuJoCo C
backend with violent policies (``--k3``). One JSON file per form in ``--out``,
written as soon as the form is done.

Tiny CPU run:
  python scripts/reward_forms.py --backend c --seeds 1 --updates 1 \\
      --tau0-updates 1 --rollouts 2 --horizon 0.3 --taus 29 43 --out runs/forms
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

try:
    import aicsm_jax  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicsm_jax import power_curves
from aicsm_jax.io import write_json
from aicsm_jax.tasks import make_task
from aicsm_jax.tasks.ball_in_cup import REWARD_FORMS

IMPROVEMENT = 0.5  # eq. (44) reward, K1
PASS_FRACTION = 0.75  # of the seeds, K1


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--forms", nargs="+", choices=REWARD_FORMS, default=REWARD_FORMS)
    # PoWER's sizes (phase B) and the task options: their flags from the one
    # generator (csm-optima's and TaskOptions' rows), this script's defaults
    from aicsm_jax import _flags

    _flags.add_dataclass_flags(
        p,
        "PoWER runs",
        _flags.table()["experiments"]["csm-optima"]["options"],
        only=("seeds", "updates", "rollouts", "n_best"),
        given={
            "seeds": (16, 16),
            "updates": (10, 10),
            "rollouts": (10, 10),
            "n_best": (power_curves.DEFAULT_N_BEST, power_curves.DEFAULT_N_BEST),
        },
    )
    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=("seed", "horizon", "backend"),
        given={
            "seed": (0, 0),
            "horizon": (None, "the task's"),
            "backend": ("mjx", "mjx"),
        },
    )
    p.add_argument("--tau0-updates", type=int, default=10, help="phase A updates")
    p.add_argument(
        "--no-reuse",
        action="store_true",
        help="PoWER ranks only each update's rollouts (power.PowerConfig.reuse)",
    )
    p.add_argument("--taus", type=float, nargs="*", default=None, help="default grid")
    p.add_argument("--no-cap", action="store_true", help="uncapped penalties")
    p.add_argument("--k3", type=int, default=0, help="violent policies for K3 (C)")
    p.add_argument("--out", type=Path, default=Path("reward_forms"))
    return p.parse_args(argv)


def keys_for(seed0: int, seeds: np.ndarray, tags: np.ndarray, n_updates: int):
    """(U, B, 2): run b draws from fold_in(PRNGKey(seed0 + seeds[b]), tags[b])."""
    ks = jax.vmap(lambda s, t: jax.random.fold_in(jax.random.PRNGKey(seed0 + s), t))(
        jnp.asarray(seeds), jnp.asarray(tags)
    )
    return power_curves.fold_in_keys(ks, n_updates)


def judge(curves, taus_b, start_b, taus) -> dict:
    """K1 cells, K2 order statistics and success curves of phase B."""
    r = np.asarray(curves.reward_lin)  # (U+1, B)
    ok = np.asarray(curves.success)
    cells, k2 = [], []
    for si, start in enumerate(("demo", "tau0_policy")):
        for tau in taus:
            b = (taus_b == tau) & (start_b == si)
            gain = r[-1, b] - r[0, b]
            good = (gain >= IMPROVEMENT) | ok[-1, b]
            cells.append(
                {
                    "tau": float(tau),
                    "start": start,
                    "passes": bool(good.mean() >= PASS_FRACTION),
                    "fraction_improved_or_success": float(good.mean()),
                    "median_gain": float(np.median(gain)),
                    "success_first": float(ok[0, b].mean()),
                    "success_last": float(ok[-1, b].mean()),
                    "success_curve": ok[:, b].mean(axis=1).round(4).tolist(),
                    "median_distance_first": float(
                        np.median(np.asarray(curves.distance)[0, b])
                    ),
                    "median_distance_last": float(
                        np.median(np.asarray(curves.distance)[-1, b])
                    ),
                }
            )
    for tau in taus:
        b = taus_b == tau
        rr, ss = r[:, b].ravel(), ok[:, b].ravel()
        catch, miss = rr[ss], rr[~ss]
        if len(catch) and len(miss):
            bad = float(np.mean(catch[:, None] <= miss[None, :]))
            k2.append(
                {
                    "tau": float(tau),
                    "n_catch": len(catch),
                    "n_miss": len(miss),
                    "violated_pair_fraction": bad,
                    "min_catch_reward": float(catch.min()),
                    "max_miss_reward": float(miss.max()),
                }
            )
    n_pass = sum(c["passes"] for c in cells)
    return {
        "k1_cells_passing": n_pass,
        "k1_cells": len(cells),
        "k1_holds": n_pass == len(cells),
        "mean_success_last": float(np.mean([c["success_last"] for c in cells])),
        "k2_taus_with_violation": sum(k["violated_pair_fraction"] > 0 for k in k2),
        "k2_taus_compared": len(k2),
        "k2_violated_pair_fraction_max": max(
            (k["violated_pair_fraction"] for k in k2), default=0.0
        ),
        "cells": cells,
        "k2": k2,
    }


def k3(form: str, cap: bool, n: int, horizon) -> dict:
    """Violent policies (demo + 10 x exploration std) on MuJoCo C."""
    kw = {} if horizon is None else {"horizon": horizon}
    task = make_task(
        "ball_in_cup", backend="c", reward_form=form, cap_penalties=cap, **kw
    )
    rng = np.random.default_rng(0)
    th = task.demo_theta() + 10.0 * task.exploration_std() * rng.standard_normal(
        (n, task.n_params)
    )
    taus = rng.choice(task.tau_values, n)
    res = task.rollout(th.astype(np.float32), taus.astype(np.float32))
    r, div = np.asarray(res.reward_lin), np.asarray(res.diverged)
    fin = r[~div]
    return {
        "n": n,
        "n_diverged": int(div.sum()),
        "min_finite_reward_lin": float(fin.min()) if len(fin) else None,
        "diverged_reward_lin": float(r[div].max()) if div.any() else None,
        "holds": bool(len(fin) == 0 or not div.any() or fin.min() >= r[div].max()),
    }


def main(argv=None) -> int:
    a = parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    cap = not a.no_cap
    for form in a.forms:
        t0 = time.time()
        kw = {} if a.horizon is None else {"horizon": a.horizon}
        task = make_task(
            "ball_in_cup",
            backend=a.backend,
            reward_form=form,
            cap_penalties=cap,
            **kw,
        )
        taus = np.asarray(a.taus if a.taus else task.tau_values, np.float32)
        S, K = a.seeds, len(taus)
        seed_b = np.tile(np.arange(S), 2 * K)
        taus_b = np.tile(np.repeat(taus, S), 2)
        start_b = np.repeat(np.arange(2), K * S)
        B = len(taus_b)
        cfg = power_curves.config(
            task,
            max(a.updates, a.tau0_updates),
            a.rollouts,
            a.n_best,
            reuse=not a.no_reuse,
        )
        # On MJX phase A uses phase B's batch size so both share one program.
        B_a = B if a.backend == "mjx" else S
        run_a = power_curves.make_power_curves(task, cfg)
        seeds_a = np.arange(B_a)  # beyond S: more seeds of the tau0 curve
        ka = keys_for(a.seed, seeds_a, np.zeros(B_a, np.int32), a.tau0_updates)
        demo_b = jnp.broadcast_to(jnp.asarray(task.demo_theta()), (B_a, task.n_params))
        ca = run_a(ka, jnp.full(B_a, task.tau0, jnp.float32), demo_b)
        theta_tau0 = np.asarray(ca.theta[-1, :S])
        success_tau0 = np.asarray(ca.success).mean(axis=1)
        t_a = time.time() - t0

        start = np.where(
            start_b[:, None] == 0, task.demo_theta()[None, :], theta_tau0[seed_b]
        ).astype(np.float32)
        tags = 1 + 100 * start_b + np.searchsorted(taus, taus_b)
        kb = keys_for(a.seed, seed_b, tags.astype(np.int32), a.updates)
        cb = run_a(kb, jnp.asarray(taus_b), jnp.asarray(start))
        out = judge(cb, taus_b, start_b, taus)
        out.update(
            form=form,
            cap_penalties=cap,
            backend=a.backend,
            seeds=S,
            first_seed=a.seed,
            updates=a.updates,
            tau0_updates=a.tau0_updates,
            rollouts=a.rollouts,
            n_best=a.n_best,
            reuse=not a.no_reuse,
            horizon=task.horizon,
            tau0_success_curve=success_tau0.round(4).tolist(),
            tau0_seeds=B_a,
            seconds_phase_a=round(t_a, 1),
            seconds=round(time.time() - t0, 1),
            devices=str(jax.devices()),
        )
        if a.k3:
            out["k3"] = k3(form, cap, a.k3, a.horizon)
        write_json(a.out / f"{form}.json", out)
        print(
            f"{form}: K1 {out['k1_cells_passing']}/{out['k1_cells']} cells, "
            f"K2 violations at {out['k2_taus_with_violation']}/"
            f"{out['k2_taus_compared']} taus, success@last "
            f"{out['mean_success_last']:.3f}, {out['seconds']:.0f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
