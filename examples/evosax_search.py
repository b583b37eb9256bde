"""Any evosax strategy searching a task's policies at one task parameter.

``aicsm_jax.interop.TaskProblem`` is an evosax ``Problem``: a solution is a
policy (in the task's exploration-scaled coordinates, 0 = the demonstration),
its fitness minus the task's reward. Here CMA-ES (or any strategy named by
``--strategy``, e.g. Sep_CMA_ES, PGPE, SimpleES) improves the demonstration of
ball-in-a-cup at tau = 40 cm, simulated by MuJoCo C:

    python examples/evosax_search.py --task ball_in_cup --tau 40 --generations 30

Prints a JSON line: the reward of the demonstration and of the best policy found
in each generation. Needs evosax: pip install -e ".[es]".
"""

from __future__ import annotations

import argparse
import json

import evosax.algorithms
import jax
import jax.numpy as jnp

from aicsm_jax.interop import MUJOCO_TASKS, TaskProblem


def search(
    problem: TaskProblem,
    strategy: str,
    generations: int,
    population: int,
    seed: int = 0,
):
    """Runs ``strategy`` on ``problem``; returns (best policy (P,), the best
    reward of each generation)."""
    es = getattr(evosax.algorithms, strategy)(
        population_size=population, solution=jnp.zeros(problem.num_dims)
    )
    params = es.default_params
    key = jax.random.PRNGKey(seed)
    key, key_init = jax.random.split(key)
    state = es.init(key_init, jnp.zeros(problem.num_dims), params)  # the demo
    pstate = problem.init(key_init)
    best = []
    for _ in range(generations):
        key, key_ask, key_eval, key_tell = jax.random.split(key, 4)
        population_y, state = es.ask(key_ask, state, params)
        fitness, pstate, _metrics = problem.eval(key_eval, population_y, pstate)
        state, _ = es.tell(key_tell, population_y, fitness, state, params)
        best.append(float(-fitness.min()))
    return problem.theta(state.best_solution), best


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="ball_in_cup")
    p.add_argument("--tau", type=float, default=40.0)
    p.add_argument("--strategy", default="CMA_ES", help="an evosax.algorithms name")
    p.add_argument("--generations", type=int, default=30)
    p.add_argument("--population", type=int, default=16)
    p.add_argument("--horizon", type=float, default=None, help="episode length (s)")
    args = p.parse_args(argv)
    kw = {"backend": "c"} if args.task in MUJOCO_TASKS else {}
    if args.horizon is not None:
        kw["horizon"] = args.horizon
    problem = TaskProblem(args.task, args.tau, **kw)
    key = jax.random.PRNGKey(0)
    zero = jnp.zeros((1, problem.num_dims))  # y = 0: the demonstration
    demo_fitness, _, _ = problem.eval(key, zero, problem.init(key))
    theta, best = search(problem, args.strategy, args.generations, args.population)
    out = {
        "task": problem.task.name,
        "tau": args.tau,
        "strategy": args.strategy,
        "demo_reward": float(-demo_fitness[0]),
        "best_reward_per_generation": best,
        "best_theta": [float(x) for x in theta],
    }
    print(json.dumps({k: v for k, v in out.items() if k != "best_theta"}))
    return out


if __name__ == "__main__":
    main()
