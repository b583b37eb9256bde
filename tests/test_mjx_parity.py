"""MJX against MuJoCo C on the ball-in-a-cup scene.

The same compiled MjModel goes to ``mujoco.mj_step`` (float64) and, through
``mjx.put_model``, to MJX (float32 on this CPU): same options, same initial
state, same control sequence (the demo's joint targets, held for each 10 ms
control period). The ball and rim positions are compared at every control step.

With the scene's own solver settings, with the "fast" preset (four Newton
iterations, four line-search iterations, dense Jacobian) and with MJX-Warp
(``impl="warp"``, run where warp-lang and an NVIDIA GPU are; skipped with the
reason elsewhere), so that a speed setting is kept only where MJX still runs
MuJoCo C's physics. The same tolerances hold for every one.

Tolerance: 1 mm over the first 0.5 s (the ball swings on a taut string, no
contact) and 5 mm over the whole 2.5 s episode (string slack and taut again,
ball-cup contacts: the demo catches at 35 cm). The difference is float32
rounding (about 1e-7 m on positions of order 1 m) carried by the dynamics;
measured on a 2-core x86 CPU it stayed below 1e-5 m for the whole episode, so
the bounds leave two orders of magnitude for other CPUs and XLA versions
while staying far below what the reward resolves (the cup's 4.5 cm inner
radius, the ball's 2 cm radius).
"""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from aicsm_jax.tasks import inspect
from aicsm_jax.tasks.ball_in_cup import BallInCup
from aicsm_jax.tasks.physics import Trajectory

TAUS = (35.0, 37.0)  # the demo catches at 35 cm (ball-cup contacts), misses at 37


@pytest.fixture(scope="module", params=["default", "fast", "warp"])
def task(request):
    """The scene with its own solver settings, with the fast preset
    (``scene.PHYSICS_PRESETS``) and with MJX-Warp (where it can run: warp-lang
    and an NVIDIA GPU): a setting is kept only where parity holds."""
    if request.param == "warp":
        from aicsm_jax.tasks.physics import warp_available

        why = warp_available()
        if why is not None:
            pytest.skip(f"MJX-Warp parity needs warp-lang and an NVIDIA GPU: {why}")
        return BallInCup(batch_mode="vmap", physics=request.param)
    return BallInCup(batch_mode="map", physics=request.param)


def _c_trajectory(task, theta, tau):
    """Sensordata (T, 9) after each control period, stepped by mujoco.mj_step."""
    m = task.c_model(tau)
    d = mujoco.MjData(m)
    mujoco.mj_setState(
        m, d, inspect.initial_state_c(task, tau), mujoco.mjtState.mjSTATE_FULLPHYSICS
    )
    ctrl = inspect.controls(task, theta)[0][0]
    rows = []
    for u in ctrl:
        d.ctrl[:] = u
        for _ in range(task.n_substeps):
            mujoco.mj_step(m, d)
        rows.append(d.sensordata.copy())
    return np.array(rows)


def test_options_are_identical(task):
    mx = inspect.mjx_model(task)
    for tau in TAUS:
        opt = task.c_model(tau).opt
        assert float(mx.opt.timestep) == pytest.approx(opt.timestep, rel=1e-6)
        assert int(mx.opt.iterations) == opt.iterations
        assert int(mx.opt.ls_iterations) == opt.ls_iterations
        assert int(mx.opt.integrator) == opt.integrator
        assert int(mx.opt.solver) == opt.solver
        assert int(mx.opt.cone) == opt.cone
        assert int(mx.opt.jacobian) == opt.jacobian
        assert opt.iterations == task.mj_model.opt.iterations
        assert task.c_model(tau).tendon_range[0, 1] == pytest.approx(tau / 100)


@pytest.mark.parametrize("tau", TAUS)
def test_mjx_matches_mujoco_c(task, tau):
    theta = task.demo_theta()
    sens_c = _c_trajectory(task, theta, tau)
    sens_x = inspect.trajectory_mjx(task, theta, tau)["sensordata"]
    assert sens_x.shape == sens_c.shape == (task.n_control, 9)
    ball = np.linalg.norm(sens_x[:, 0:3] - sens_c[:, 0:3], axis=1)
    rim = np.linalg.norm(sens_x[:, 3:6] - sens_c[:, 3:6], axis=1)
    k = round(0.5 / 0.01)
    assert ball[:k].max() < 1e-3 and rim[:k].max() < 1e-3
    assert ball.max() < 5e-3 and rim.max() < 5e-3
    # The ball really moved (a trivially still scene would pass too).
    assert np.ptp(sens_c[:, 0]) > 0.3


def test_episode_rewards_agree(task):
    """Rewards scored from the MJX trajectories agree with the MuJoCo C rollouts."""
    thetas = np.tile(task.demo_theta(), (len(TAUS), 1))
    c = task.rollout_info_c(thetas, TAUS)
    runs = [inspect.trajectory_mjx(task, thetas[0], tau) for tau in TAUS]
    traj = Trajectory(
        *(jnp.asarray(np.stack([r[k] for r in runs])) for k in Trajectory._fields)
    )
    x = task._score_batch(traj, jnp.asarray(TAUS), task._plan_batch(thetas))
    np.testing.assert_allclose(x.result.distance, c.result.distance, atol=1e-3)
    np.testing.assert_allclose(x.result.reward_lin, c.result.reward_lin, atol=1e-2)
    np.testing.assert_array_equal(x.result.success, c.result.success)
    np.testing.assert_array_equal(
        c.result.success, [True, False]
    )  # the demo catches at 35


def test_warp_impl_says_in_one_line_why_it_cannot_run_here():
    """Without warp-lang or an NVIDIA GPU, asking for MJX-Warp fails before any
    tracing with the reason and the fix (CI's CPU machine takes this path)."""
    from aicsm_jax.tasks import make_task
    from aicsm_jax.tasks.physics import warp_available

    why = warp_available()
    if why is None:
        pytest.skip("MJX-Warp can run on this machine")
    with pytest.raises(ValueError, match="cannot run here") as e:
        make_task("ball_in_cup", impl="warp", batch_mode="map")
    assert "\n" not in str(e.value) and why in str(e.value)
    with pytest.raises(ValueError, match="not to 'toy'"):
        make_task("toy", impl="warp")
    with pytest.raises(ValueError, match="impl must be one of"):
        make_task("ball_in_cup", impl="cuda")
