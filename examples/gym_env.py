"""A task as a Gymnasium environment: one episode = one rollout.

``aicsm_jax.interop.TaskEnv`` observes the task parameter tau, takes a whole
policy parameter vector as its action, and ends each episode after one step
with the task's reward. Here a (1+1) random search, the simplest agent, improves
the demonstration of ball-in-a-cup at tau = 40 cm (MuJoCo C):

    python examples/gym_env.py --task ball_in_cup --tau 40 --episodes 50

Prints a JSON line: the demonstration's reward and the best reward after each
episode. Needs gymnasium: pip install -e ".[gym]".
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from aicsm_jax.interop import TaskEnv


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="ball_in_cup")
    p.add_argument("--tau", type=float, default=40.0)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--step", type=float, default=0.3, help="x the exploration std")
    p.add_argument("--horizon", type=float, default=None, help="episode length (s)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    env = TaskEnv(
        args.task, **({} if args.horizon is None else {"horizon": args.horizon})
    )
    rng = np.random.default_rng(args.seed)
    theta = np.asarray(env.task.demo_theta(), np.float32)
    std = args.step * np.asarray(env.task.exploration_std(), np.float32)

    env.reset(seed=args.seed, options={"tau": args.tau})
    _, best, *_ = env.step(theta)
    demo, history = best, []
    for _ in range(args.episodes):
        env.reset(options={"tau": args.tau})
        candidate = theta + std * rng.standard_normal(theta.shape).astype(np.float32)
        _, reward, terminated, _, info = env.step(candidate)
        assert terminated  # every episode is one step
        if reward > best:
            theta, best = candidate, reward
        history.append(best)
    env.close()
    out = {
        "task": env.task.name,
        "tau": args.tau,
        "demo_reward": demo,
        "best_reward_per_episode": history,
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
