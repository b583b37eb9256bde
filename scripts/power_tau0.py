"""PoWER on tau0 (ball-in-a-cup 35 cm, basketball 180 cm) from the demo, many seeds.

Thesis 5.4: PoWER on tau0 converged after 6 updates. For every seed this runs
``--updates`` PoWER updates (aicsm_jax.power) of ``--rollouts`` rollouts each,
starting from the demo's DMP weights with the task's exploration std, returns
R of eq. (41); after every update (and before the first) the mean policy is
evaluated. It reports per seed the first update after which the mean policy
succeeds and the fraction of seeds that succeed within 10 updates, and writes
a JSON file.

``--sim mjx`` (default) runs the whole experiment as one jitted function of a
key: all seeds' rollouts and mean policies of an update form one batch of
worlds (vmapped on a GPU, ``lax.map`` on the CPU). ``--sim c`` runs the same
algorithm with MuJoCo C rollouts from Python (fast on a CPU).

Tiny CPU run:
  python scripts/power_tau0.py --seeds 2 --updates 2 --rollouts 4 --horizon 0.3 \
      --out runs/power_tau0.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicsm_jax import power
from aicsm_jax.tasks import make_task
from aicsm_jax.tasks.base import Task


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=16, help="independent PoWER runs")
    p.add_argument("--updates", type=int, default=10, help="PoWER updates per run")
    p.add_argument("--rollouts", type=int, default=12, help="rollouts per update N")
    p.add_argument("--n-best", type=int, default=10, help="importance sampler size")
    p.add_argument(
        "--sigma-scale",
        type=float,
        default=1.0,
        help="multiplies the task's exploration std",
    )
    p.add_argument("--horizon", type=float, default=None, help="episode length, s")
    p.add_argument(
        "--task", choices=("ball_in_cup", "basketball"), default="ball_in_cup"
    )
    p.add_argument(
        "--tau", type=float, default=None, help="task parameter (default tau0)"
    )
    p.add_argument("--sim", choices=("mjx", "c"), default="mjx")
    p.add_argument("--batch-mode", choices=("auto", "vmap", "map"), default="auto")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the study")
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


def make_run(
    task: Task,
    cfg: power.PowerConfig,
    n_seeds: int,
    n_updates: int,
    tau: float,
    sigma_scale: float = 1.0,
):
    """Returns run(key) -> (mean-policy results (n_updates + 1, S), thetas (S, P)).

    Row u of the results is the mean policy after u updates.
    """
    theta0 = jnp.asarray(task.demo_theta())
    sigma0 = jnp.asarray(task.exploration_std() * sigma_scale)

    def evaluate(thetas):  # (S, K, P) -> RolloutResult of (S, K)
        s, k, p = thetas.shape
        r = task.evaluate(
            thetas.reshape(s * k, p), jnp.full((s * k,), tau, thetas.dtype)
        )
        return jax.tree_util.tree_map(lambda x: x.reshape(s, k), r)

    def step(states, key):
        keys = jax.random.split(key, n_seeds)
        samples = jax.vmap(lambda k, st: power.sample(k, cfg, st))(keys, states)
        # One batch of worlds: every seed's N rollouts and its mean policy.
        batch = jnp.concatenate([samples, states.theta[:, None]], axis=1)
        res = evaluate(batch)
        states = jax.vmap(lambda st, th, r: power.update(cfg, st, th, r))(
            states, samples, res.reward_exp[:, :-1]
        )
        mean = jax.tree_util.tree_map(lambda x: x[:, -1], res)
        return states, mean

    def run(key):
        states = jax.vmap(lambda _: power.init(cfg, theta0, sigma0))(
            jnp.arange(n_seeds)
        )
        states, means = jax.lax.scan(step, states, jax.random.split(key, n_updates))
        last = jax.tree_util.tree_map(
            lambda x: x[:, 0], evaluate(states.theta[:, None])
        )
        return jax.tree_util.tree_map(
            lambda a, b: jnp.concatenate([a, b[None]]), means, last
        ), states.theta

    return run


def run_c(
    task: Task,
    cfg: power.PowerConfig,
    n_seeds: int,
    n_updates: int,
    tau: float,
    key,
    sigma_scale: float = 1.0,
):
    """The same algorithm with MuJoCo C rollouts, from Python."""
    theta0 = jnp.asarray(task.demo_theta())
    sigma0 = jnp.asarray(task.exploration_std() * sigma_scale)
    states = [power.init(cfg, theta0, sigma0) for _ in range(n_seeds)]
    keys = list(jax.random.split(key, n_seeds))
    hist = []
    for it in range(n_updates + 1):
        means = np.stack([np.asarray(s.theta) for s in states])
        if it == n_updates:
            hist.append(task.rollout_c(means, np.full(n_seeds, tau)))
            break
        samples = []
        for i in range(n_seeds):
            keys[i], k = jax.random.split(keys[i])
            samples.append(np.asarray(power.sample(k, cfg, states[i])))
        batch = np.concatenate([np.concatenate(samples), means])
        res = task.rollout_c(batch, np.full(len(batch), tau))
        n = n_seeds * cfg.n_rollouts
        ret = np.asarray(res.reward_exp[:n]).reshape(n_seeds, cfg.n_rollouts)
        hist.append(jax.tree_util.tree_map(lambda x, n=n: np.asarray(x)[n:], res))
        states = [
            power.update(cfg, s, jnp.asarray(x), jnp.asarray(r))
            for s, x, r in zip(states, samples, ret)
        ]
    means = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *hist)
    return means, np.stack([np.asarray(s.theta) for s in states])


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
        "sim": args.sim,
        "device": device,
        "wall_s": wall_s,
        "first_success_update": first,
        "success_within_updates": within,
        "fraction_success_within": frac,
        "median_first_success": float(np.median(firsts)) if firsts else None,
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
    kw = {} if args.horizon is None else {"horizon": args.horizon}
    task = make_task(args.task, batch_mode=args.batch_mode, **kw)
    if args.tau is None:
        args.tau = float(task.tau0)
    cfg = power.PowerConfig(
        n_params=task.n_params,
        n_rollouts=args.rollouts,
        n_best=args.n_best,
        memory=max(100, args.n_best),
    )
    key = jax.random.PRNGKey(args.seed)
    t0 = time.time()
    if args.sim == "mjx":
        run = jax.jit(
            make_run(task, cfg, args.seeds, args.updates, args.tau, args.sigma_scale)
        )
        means, thetas = jax.block_until_ready(run(key))
        device = str(jax.devices()[0])
    else:
        means, thetas = run_c(
            task, cfg, args.seeds, args.updates, args.tau, key, args.sigma_scale
        )
        device = "mujoco C (cpu)"
    record = summarise(means, args, time.time() - t0, device)
    if args.save_thetas is not None:
        # (updates + 1, seeds, P) or (seeds, P): keep the final mean policy per seed
        th = np.asarray(thetas)
        np.save(args.save_thetas, th[-1] if th.ndim == 3 else th)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(args.out.suffix + ".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(args.out)
    print(f"first success per seed: {record['first_success_update']}")
    print(
        f"fraction of seeds succeeding within {record['success_within_updates']} "
        f"updates: {record['fraction_success_within']:.2f}  "
        f"(wall {record['wall_s']:.1f} s, {device}) -> {args.out}"
    )
    return record


if __name__ == "__main__":
    main()
