"""MuJoCo C through a callback: same numbers as the task's C path, jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.learners import Learner, LearnerConfig
from aicsm_jax.tasks import inspect, make_task


@pytest.fixture(scope="module", params=["ball_in_cup", "basketball"])
def ctask(request):
    return make_task(request.param, backend="c", horizon=0.5)


def test_evaluate_matches_rollout_c_eager_jit_vmap(ctask):
    rng = np.random.default_rng(0)
    taus = ctask.tau_values[:4]
    th = (
        ctask.demo_theta()[None]
        + rng.normal(size=(4, ctask.n_params)).astype(np.float32)
        * ctask.exploration_std()[None]
    )
    ref = ctask._task.rollout_c(th, taus)
    got = jax.jit(ctask.evaluate)(jnp.asarray(th), jnp.asarray(taus))
    # Same physics; the plan and the score are traced into the calling program,
    # so floats agree to rounding and the booleans exactly.
    for f, a, b in zip(ref._fields, got, ref, strict=True):
        if np.asarray(b).dtype == bool:
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f)
        else:
            np.testing.assert_allclose(
                np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6, err_msg=f
            )
    # vmapped over two groups: one batch reaches MuJoCo C, same answers
    both = jax.vmap(ctask.evaluate)(
        jnp.asarray(th).reshape(2, 2, -1), taus.reshape(2, 2)
    )
    np.testing.assert_allclose(
        np.asarray(both.reward_lin).reshape(-1), ref.reward_lin, rtol=1e-5, atol=1e-6
    )


def test_the_physics_callback_calls_no_jax(ctask):
    """JAX called inside a pure_callback can deadlock on the CPU (it hung two
    studies): the callback's work, from empty caches on, touches no JAX."""
    import sys

    task = make_task(ctask.name, horizon=0.3)  # fresh: no cached models or states
    taus = task.tau_values[:3]
    thetas = np.broadcast_to(task.demo_theta(), (3, task.n_params))
    ctrl, _, _ = inspect.controls(task, thetas)
    calls = []

    def profile(frame, event, arg):
        if event == "call" and "/jax/" in frame.f_code.co_filename.replace("\\", "/"):
            calls.append(frame.f_code.co_name)
        elif event == "c_call" and (
            "jax" in str(getattr(arg, "__module__", "") or "")
            or "Pjit" in type(arg).__name__
        ):
            calls.append(repr(arg))

    sys.setprofile(profile)
    try:
        out = inspect.physics_c(task, ctrl, taus)
    finally:
        sys.setprofile(None)
    assert not calls, f"JAX called inside the physics callback: {calls[:5]}"
    assert all(x.dtype == np.float32 and x.shape[:2] == ctrl.shape[:2] for x in out)


def test_learner_runs_on_c_backend(ctask):
    cfg = LearnerConfig(
        n_updates=4,
        n_init_updates=2,
        delta=1,
        n_rollouts=3,
        n_best=3,
        gp_steps=10,
        gp_restarts=1,
    )
    run = jax.jit(jax.vmap(Learner(ctask, cfg).run))
    h = run(jax.random.split(jax.random.PRNGKey(0), 2))
    assert h.sp_exp.shape == (2, 4)
    assert np.all(np.isfinite(np.asarray(h.sp_lin)))


def test_bad_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        make_task("ball_in_cup", backend="gpu")


def test_cli_rollout_prints_json(capsys):
    import json

    from aicsm_jax import cli

    assert (
        cli.main(
            [
                "rollout",
                "--task",
                "ball_in_cup",
                "--tau",
                "35",
                "--policy",
                "demo",
                "--backend",
                "c",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    res = json.loads(out[out.index("{") :])
    assert res["tau"] == 35.0 and res["success"] is True  # the demo catches at tau0
    assert 0.0 < res["reward_exp"] < 1.0
    with pytest.raises(SystemExit, match="tau must lie"):
        cli.main(["rollout", "--task", "ball_in_cup", "--tau", "50", "--backend", "c"])


def test_cached_pool_and_states_give_the_fresh_rollout_in_any_order(ctask):
    """The cached thread pool, MjData and initial states change no number: the
    same worlds in another order, or again, give bit-identical states, equal to a
    rollout on fresh MjData (no warm-start or other state leaks between calls)."""
    import mujoco
    from mujoco import rollout as mj_rollout

    task = ctask._task
    rng = np.random.default_rng(1)
    taus = rng.choice(task.tau_values, size=5).astype(np.float32)
    th = (
        task.demo_theta()[None]
        + rng.normal(size=(5, task.n_params)).astype(np.float32)
        * task.exploration_std()[None]
    )
    ctrl, _, _ = inspect.controls(task, th)
    models = [task.c_model(t) for t in taus]
    sub = task.n_substeps
    fresh, _ = mj_rollout.rollout(
        models,
        [mujoco.MjData(models[0]) for _ in range(2)],
        np.stack([inspect.initial_state_c(task, t) for t in taus]),
        np.repeat(ctrl, sub, axis=1),
    )
    fresh = fresh[:, sub - 1 :: sub]
    cr = inspect.c_rollout(task)
    a, _ = cr.run(ctrl, taus, 2)
    b, _ = cr.run(ctrl[::-1], taus[::-1], 2)
    c, _ = cr.run(ctrl, taus, 1)
    np.testing.assert_array_equal(a, fresh)
    np.testing.assert_array_equal(b[::-1], fresh)
    np.testing.assert_array_equal(c, fresh)
    with pytest.raises(ValueError, match="ctrl must be"):
        cr.run(ctrl[:2], taus, 2)
