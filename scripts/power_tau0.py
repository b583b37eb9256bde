"""PoWER on tau0 (ball-in-a-cup 35 cm, basketball 180 cm) from the demo, many seeds.

Thesis 5.4: PoWER on tau0 converged after 6 updates. For every seed this runs
``--updates`` PoWER updates (aicsm_jax.power) of ``--rollouts`` rollouts each,
starting from the demo's DMP weights with the task's exploration std, returns
R of eq. (41); after every update (and before the first) the mean policy is
evaluated. It reports per seed the first update after which the mean policy
succeeds and the fraction of seeds that succeed within 10 updates, and writes
a JSON file.

The whole experiment is one jitted function of a key
(``aicsm_jax.power_curves``): all seeds' rollouts of an update form one batch
of worlds (vmapped on a GPU, ``lax.map`` on the CPU). ``--backend c`` runs the
same program with MuJoCo C rollouts through a callback (fast on a CPU).

Tiny CPU run:
  python scripts/power_tau0.py --seeds 2 --updates 2 --rollouts 4 --horizon 0.3 \
      --backend c --out runs/power_tau0.json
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
from aicsm_jax.experiments.common import task_kwargs
from aicsm_jax.io import write_json
from aicsm_jax.tasks import make_task
from aicsm_jax.tasks.scene import PHYSICS_PRESETS


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # PoWER's sizes: the csm-optima experiment's options (the same PoWER runs
    # from the demo), their flags from the one generator, this script's defaults
    from aicsm_jax import _flags

    _flags.add_dataclass_flags(
        p,
        "PoWER runs",
        _flags.table()["experiments"]["csm-optima"]["options"],
        only=("seeds", "updates", "rollouts", "n_best"),
        given={
            "seeds": (16, 16),
            "updates": (10, 10),
            "rollouts": (12, 12),
            "n_best": (power_curves.DEFAULT_N_BEST, power_curves.DEFAULT_N_BEST),
        },
        aliases={"seeds": ["--n-seeds"]},
    )
    p.add_argument(
        "--sigma-scale",
        type=float,
        default=1.0,
        help="multiplies the task's exploration std",
    )
    p.add_argument(
        "--task", choices=("ball_in_cup", "basketball"), default="ball_in_cup"
    )
    p.add_argument(
        "--tau", type=float, default=None, help="task parameter (default tau0)"
    )
    p.add_argument(
        "--backend",
        choices=("mjx", "c"),
        default="mjx",
        help="physics: MJX (fast on a GPU) or MuJoCo C (fast on a CPU)",
    )
    p.add_argument(
        "--physics",
        choices=sorted(PHYSICS_PRESETS),
        default=None,
        help="solver settings of the scene (docs/scenes.md) (default: the scene's)",
    )
    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=("seed", "horizon", "batch_mode"),
        given={
            "seed": (0, 0),
            "horizon": (None, "the task's"),
            "batch_mode": ("auto", "auto"),
        },
    )
    p.add_argument("--out", type=Path, default=Path("power_tau0.json"))
    p.add_argument(
        "--save-thetas", type=Path, default=None, help=".npy of the final mean policies"
    )
    args = p.parse_args(argv)
    for name in ("seeds", "updates", "rollouts", "n_best"):
        if getattr(args, name) < 1:
            p.error(
                f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}"
            )
    return args


def run_power(task, args):
    """PoWER from the demo on ``args.tau`` for every seed, as one batch.

    Update u of every seed draws from ``split(split(key, updates)[u], seeds)``.

    Returns:
      (curves with leaves (updates + 1, seeds, ...), final mean policies (S, P)).
    """
    cfg = power_curves.config(task, args.updates, args.rollouts, args.n_best)
    sigma0 = np.asarray(task.exploration_std()) * args.sigma_scale
    run = power_curves.make_power_curves(task, cfg, sigma0=sigma0)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.updates)
    keys = jax.vmap(lambda k: jax.random.split(k, args.seeds))(keys)
    taus = jnp.full((args.seeds,), args.tau, jnp.float32)
    curves = jax.block_until_ready(run(keys, taus))
    return curves, np.asarray(curves.theta[-1])


def summarise(means, args, wall_s: float, device: str) -> dict:
    """The JSON record: per-seed first success, success fraction, curves."""
    success = np.asarray(means.success, bool)  # (U + 1, S), row u: after u updates
    first = []
    for s in range(success.shape[1]):
        hits = np.nonzero(success[:, s])[0]
        first.append(int(hits[0]) if hits.size else None)
    within = min(10, args.updates)
    frac = float(np.mean([f is not None and f <= within for f in first]))
    firsts = [f for f in first if f is not None]
    return {
        "task": args.task,
        "tau_cm": args.tau,
        "seeds": args.seeds,
        "updates": args.updates,
        "rollouts_per_update": args.rollouts,
        "n_best": args.n_best,
        "sigma_scale": args.sigma_scale,
        "horizon_s": args.horizon,
        "backend": args.backend,
        "physics": args.physics,
        "device": device,
        "wall_s": wall_s,
        "first_success_update": first,
        "success_within_updates": within,
        "fraction_success_within": frac,
        "median_first_success": float(np.median(firsts)) if firsts else None,
        "success_fraction_per_update": success.mean(axis=1).round(4).tolist(),
        "mean_policy": {
            "reward_exp": np.asarray(means.reward_exp, float).tolist(),
            "reward_lin": np.asarray(means.reward_lin, float).tolist(),
            "distance_m": np.asarray(means.distance, float).tolist(),
            "success": success.tolist(),
            "diverged": np.asarray(means.diverged, bool).tolist(),
        },
    }


def main(argv=None) -> dict:
    args = parse_args(argv)
    task = make_task(
        args.task, batch_mode=args.batch_mode, **task_kwargs(args.task, args)
    )
    if args.tau is None:
        args.tau = float(task.tau0)
    t0 = time.time()
    means, thetas = run_power(task, args)
    device = "mujoco C (cpu)" if args.backend == "c" else str(jax.devices()[0])
    record = summarise(means, args, time.time() - t0, device)
    if args.save_thetas is not None:
        np.save(args.save_thetas, thetas)  # the final mean policy per seed
    write_json(args.out, record)
    print(f"first success per seed: {record['first_success_update']}")
    print(
        f"fraction of seeds succeeding within {record['success_within_updates']} "
        f"updates: {record['fraction_success_within']:.2f}  "
        f"(wall {record['wall_s']:.1f} s, {device}) -> {args.out}"
    )
    return record


if __name__ == "__main__":
    main()
