"""Interop (aicsm_jax.interop): the evosax Problem and the Gymnasium Env, each
checked against our own evaluation, and their examples at toy size."""

import importlib
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.tasks import make_task

ROOT = Path(__file__).resolve().parents[1]
TAU = 33.0  # cm, a point of the toy task's range other than tau0


def _example(name: str, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    return importlib.import_module(f"examples.{name}")


# -------------------------------------------------------------------- evosax
def test_problem_fitness_is_minus_our_reward_in_scaled_and_theta_space():
    pytest.importorskip("evosax")
    from aicsm_jax.interop import TaskProblem

    task = make_task("toy")
    key = jax.random.PRNGKey(1)
    y = jax.random.normal(key, (5, task.n_params))
    theta = task.demo_theta() + task.exploration_std() * np.asarray(y)
    ref = task.rollout(theta, np.full(5, TAU, np.float32))
    for scaled, solutions in ((True, y), (False, jnp.asarray(theta))):
        problem = TaskProblem(task, TAU, scaled=scaled)
        assert problem.num_dims == task.n_params
        state = problem.init(key)
        fitness, state2, metrics = problem.eval(key, solutions, state)
        assert fitness.shape == (5,) and int(state2.counter) == 1
        np.testing.assert_allclose(fitness, -ref.reward_exp, rtol=1e-5)
        np.testing.assert_allclose(metrics["distance"], ref.distance, rtol=1e-5)
        assert metrics["success"].dtype == jnp.bool_
        assert problem.sample(key).shape == (task.n_params,)
    lin = TaskProblem(task, TAU, reward="reward_lin")
    np.testing.assert_allclose(
        lin.eval(key, y, lin.init(key))[0], -ref.reward_lin, rtol=1e-5
    )
    scaled = TaskProblem(task, TAU)
    np.testing.assert_allclose(scaled.theta(y), theta, rtol=1e-6)
    np.testing.assert_allclose(problem.theta(theta), theta)  # scaled=False


def test_problem_refuses_bad_input_in_one_line():
    pytest.importorskip("evosax")
    from aicsm_jax.interop import TaskProblem

    task = make_task("toy")
    with pytest.raises(ValueError, match=r"tau must lie in \[29, 43\] cm, got \[50"):
        TaskProblem(task, 50.0)
    with pytest.raises(ValueError, match="reward must be one of"):
        TaskProblem(task, TAU, reward="reward")
    problem = TaskProblem(task, TAU)
    with pytest.raises(ValueError, match=r"shape \(N, 8\) for task toy, got \(3, 7\)"):
        key = jax.random.PRNGKey(0)
        problem.eval(key, jnp.zeros((3, 7)), problem.init(key))


def test_evosax_example_improves_the_demo_on_the_toy_task(monkeypatch, capsys):
    pytest.importorskip("evosax")
    ex = _example("evosax_search", monkeypatch)
    argv = ["--task", "toy", "--tau", str(TAU), "--generations", "4"]
    out = ex.main([*argv, "--population", "8"])
    assert json.loads(capsys.readouterr().out)["strategy"] == "CMA_ES"
    best = out["best_reward_per_generation"]
    assert len(best) == 4 and max(best) > out["demo_reward"]
    task = make_task("toy")
    # the policy it returns scores what the search says, by our own rollout
    theta = np.asarray(out["best_theta"], np.float32)
    got = float(task.rollout(theta[None], np.array([TAU], np.float32)).reward_exp[0])
    assert got == pytest.approx(max(best), rel=1e-5)


# ----------------------------------------------------------------- gymnasium
@pytest.fixture(scope="module")
def env():
    pytest.importorskip("gymnasium")
    from aicsm_jax.interop import TaskEnv

    # MuJoCo C, a 0.2 s episode: the checks need a few rollouts, not a catch
    return TaskEnv("ball_in_cup", horizon=0.2)


# The action is a policy parameter vector, unbounded by design (DMP weights);
# the checker's advice to bound and normalise a Box action space is noted.
@pytest.mark.filterwarnings("ignore:.*Box action space:UserWarning")
def test_gymnasium_env_checker_passes(env):
    from gymnasium.utils.env_checker import check_env

    assert env.task.backend == "c"
    check_env(env, skip_render_check=True)


def test_env_step_is_one_rollout_at_the_reset_task_parameter(env):
    obs, info = env.reset(seed=3, options={"tau": 40.0})
    assert obs.dtype == np.float32 and obs.tolist() == [40.0]
    theta = np.asarray(env.task.demo_theta(), np.float32)
    obs2, reward, terminated, truncated, info = env.step(theta)
    ref = env.task.rollout_c(theta[None], np.array([40.0], np.float32))
    assert terminated and not truncated and obs2.tolist() == [40.0]
    assert reward == pytest.approx(float(ref.reward_exp[0]), rel=1e-6)
    assert info["distance"] == pytest.approx(float(ref.distance[0]), rel=1e-6)
    assert isinstance(info["success"], bool)
    # without options, tau is drawn from the range with the env's seed
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    assert a == b and 29.0 <= a[0] <= 43.0
    with pytest.raises(ValueError, match=r"policy of shape \(40,\), got \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"tau must lie in \[29, 43\] cm"):
        env.reset(options={"tau": 10.0})


def test_gym_example_improves_the_demo_on_the_toy_task(monkeypatch, capsys):
    pytest.importorskip("gymnasium")
    ex = _example("gym_env", monkeypatch)
    out = ex.main(["--task", "toy", "--tau", str(TAU), "--episodes", "20"])
    assert json.loads(capsys.readouterr().out)["task"] == "toy"
    best = out["best_reward_per_episode"]
    assert len(best) == 20 and np.all(np.diff(best) >= 0)
    assert best[-1] > out["demo_reward"]
