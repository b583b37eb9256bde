"""Where random task order fails on ball-in-a-cup: per string length, from a study.

Reads the active and random studies of an active-vs-random run
(``<run>/active``, ``<run>/random``: results.npz with the histories and each
seed's CSM database) and writes per-string-length numbers and a figure. Per
string length success is not stored in a history (only the fraction of the
grid), so the CSM at the block end ``--update`` is rebuilt from the stored
database (the samples committed by then: stamps 0..b) and its policies are
rolled out once more on the grid (S x K rollouts, MuJoCo C); the rebuilt
CSM's success fraction and rewards are checked against the history before
anything is reported.

  RUN=results/5.4+ablation_ball_in_cup+basketball_seed3000/active-vs-random
  python scripts/random_order_analysis.py --run $RUN/ball_in_cup \\
      --update 20 \\
      --out docs/figures/beyond_random_order_ball_in_cup.png \\
      --json random_order.json
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import export, plots
from aicsm_jax.io import write_json
from aicsm_jax.learners import Learner
from aicsm_jax.spec import StudySpec
from aicsm_jax.study import load_results
from aicsm_jax.tasks import load_task


def per_tau_success(folder: Path, update: int) -> dict:
    """Rebuilds each seed's CSM after ``update`` updates (a block end) and rolls
    it out on the grid; returns per-tau success (S, K), rewards and the checks."""
    res = load_results(folder)
    spec = StudySpec.from_json(res["meta"]["spec"])
    cfg = spec.learner
    n0, d = cfg.n_init_updates, cfg.block_updates
    if update < n0 or (update - n0) % d:
        raise SystemExit(f"--update must be a block end (n0 + k delta), got {update}")
    b = (update - n0) // d  # blocks after the initial one committed by then
    task = load_task(spec.task, **spec.task_kwargs)
    lrn = Learner(task, cfg)
    db = export.saved_database(res, block=b)
    thetas = jax.jit(jax.vmap(lambda x: lrn.csm_thetas(jax.random.PRNGKey(0), x)))(db)
    S, K = thetas.shape[:2]
    ev = task.evaluate(
        thetas.reshape(S * K, -1), jnp.tile(jnp.asarray(task.tau_values), S)
    )
    succ = np.asarray(ev.success).reshape(S, K)
    r_exp = np.asarray(ev.reward_exp).reshape(S, K)
    u = update - 1
    return {
        "success": succ,
        "reward_exp": r_exp,
        "task": np.asarray(res["task"]),
        "success_rate": np.asarray(res["success_rate"]),
        "check_success_rate_max_abs": float(
            np.abs(succ.mean(1) - res["success_rate"][:, u]).max()
        ),
        "check_reward_exp_max_abs": float(
            np.abs(r_exp - res["reward_exp"][:, u]).max()
        ),
        "tau_values": np.asarray(task.tau_values),
        "n0": n0,
        "delta": d,
        "db_taus": res["db_taus"][..., 0],
        "db_stamp": res["db_stamp"],
        "db_valid": res["db_valid"],
        "n_regions": cfg.n_regions,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True, help="an active-vs-random task folder")
    p.add_argument("--update", type=int, default=20)
    p.add_argument("--out", required=True, help="the figure (PNG)")
    p.add_argument("--json", required=True, help="the numbers")
    a = p.parse_args(argv)
    run = Path(a.run)
    got = {k: per_tau_success(run / k, a.update) for k in ("active", "random")}
    taus = got["random"]["tau_values"]
    lo, hi = float(taus.min()), float(taus.max())
    edges = lo + (hi - lo) * np.arange(1, got["random"]["n_regions"]) / 3.0
    out: dict = {"update": a.update, "tau_values": taus.tolist()}
    for k, g in got.items():
        b = (a.update - g["n0"]) // g["delta"]
        committed = g["db_valid"] & (g["db_stamp"] <= b)
        # practised string lengths by then (the initial run's tau0 included)
        practised = np.stack(
            [
                np.isin(taus, g["db_taus"][i][committed[i]])
                for i in range(g["success"].shape[0])
            ]
        )
        region = np.digitize(g["db_taus"], edges)
        n_reg = np.stack(
            [
                np.bincount(region[i][committed[i]], minlength=3)
                for i in range(g["success"].shape[0])
            ]
        )
        # the age (in blocks) of each region's newest sample: the CSM's sample
        age = np.stack(
            [
                [
                    b - g["db_stamp"][i][committed[i] & (region[i] == r)].max()
                    if (committed[i] & (region[i] == r)).any()
                    else -1
                    for r in range(3)
                ]
                for i in range(g["success"].shape[0])
            ]
        )
        succ = g["success"]
        tau_region = np.digitize(taus, edges)
        missed = n_reg == 0
        out[k] = {
            "checks": {
                "success_rate_max_abs": g["check_success_rate_max_abs"],
                "reward_exp_max_abs": g["check_reward_exp_max_abs"],
            },
            "success_pct_per_tau": (100 * succ.mean(0)).tolist(),
            "success_pct_of_grid": 100 * float(succ.mean()),
            "practised_pct_per_tau": (100 * practised.mean(0)).tolist(),
            "success_pct_practised_taus": 100 * float(succ[practised].mean()),
            "success_pct_unpractised_taus": 100 * float(succ[~practised].mean())
            if (~practised).any()
            else None,
            "seeds_missing_a_region_pct": 100 * float(missed.any(1).mean()),
            "success_pct_in_missed_regions": 100
            * float(
                np.mean(
                    [
                        succ[i][tau_region == r].mean()
                        for i, r in zip(*np.nonzero(missed), strict=True)
                    ]
                )
            )
            if missed.any()
            else None,
            "success_pct_in_practised_regions": 100
            * float(
                np.mean(
                    [
                        succ[i][tau_region == r].mean()
                        for i, r in zip(*np.nonzero(~missed), strict=True)
                    ]
                )
            ),
            "success_pct_by_region_age": {
                str(age_v): 100
                * float(
                    np.mean(
                        [
                            succ[i][tau_region == r].mean()
                            for i, r in zip(*np.nonzero(age == age_v), strict=True)
                        ]
                    )
                )
                for age_v in sorted(set(age[age >= 0].ravel().tolist()))
            },
            # success in each region by how many samples it holds (practice)
            "success_pct_by_region_and_samples": {
                str(r): {
                    str(n): [
                        100
                        * float(
                            np.mean(
                                [
                                    succ[i][tau_region == r].mean()
                                    for i in np.nonzero(sel)[0]
                                ]
                            )
                        ),
                        int(sel.sum()),
                    ]
                    for n in range(int(n_reg[:, r].max()) + 1)
                    if (sel := n_reg[:, r] == n).any()
                }
                for r in range(3)
            },
            "mean_samples_per_region": n_reg.mean(0).tolist(),
            "region_age_counts": {
                str(v): int((age == v).sum()) for v in sorted(set(age.ravel().tolist()))
            },
            "first_update_at_75pct_mean_success": int(
                np.argmax(g["success_rate"].mean(0) >= 0.75) + 1
            )
            if (g["success_rate"].mean(0) >= 0.75).any()
            else None,
            "mean_success_pct_by_update": (100 * g["success_rate"].mean(0)).tolist(),
        }
    write_json(a.json, out)
    fig, (ax1, ax2) = plots.subplots(1, 2, figsize=(11, 4))
    for k, c in (("active", "C0"), ("random", "0.4")):
        ax1.plot(
            taus, out[k]["success_pct_per_tau"], "o-", color=c, label=f"{k}: success"
        )
        ax1.plot(
            taus, out[k]["practised_pct_per_tau"], ":", color=c, label=f"{k}: practised"
        )
        ax2.plot(
            np.arange(1, len(out[k]["mean_success_pct_by_update"]) + 1),
            out[k]["mean_success_pct_by_update"],
            color=c,
            label=k,
        )
    for e in edges:
        ax1.axvline(e, color="0.8", lw=1)
    ax1.set_xlabel("string length tau (cm)")
    ax1.set_ylabel(f"% of seeds, CSM after update {a.update}")
    ax1.set_title("per string length: success and practised by then")
    ax1.legend(fontsize=8)
    ax2.axhline(75, color="C3", ls="--", lw=1, label="thesis's random at 20: 75 %")
    ax2.axvline(a.update, color="0.8", lw=1)
    ax2.set_xlabel("policy updates")
    ax2.set_ylabel("% of string lengths at success (mean over seeds)")
    ax2.set_title("success over updates")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    import io as _io

    from aicsm_jax.io import atomic_write

    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    atomic_write(a.out, lambda f: f.write(buf.getvalue()))
    print(json.dumps({k: out[k]["checks"] for k in ("active", "random")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
