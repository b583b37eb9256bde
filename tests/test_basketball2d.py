"""Tests of aicsm_jax.tasks.basketball2d: basketball over (distance, height).

MuJoCo C only, except the slow MJX check: the 2-D task reuses the 1-D task's
scene, plan and score (tests/test_basketball.py), so what is new here is the
task parameter's grid, its world (the hoop at (distance, 0, height)) and the
(B, 2) task parameters through both physics paths.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.tasks import make_task
from aicsm_jax.tasks.basketball import Basketball
from aicsm_jax.tasks.basketball2d import Basketball2D


@pytest.fixture(scope="module")
def task():
    return Basketball2D()


@pytest.fixture(scope="module")
def demo_c(task):
    """MuJoCo C: the demo at all 21 task parameters."""
    info = task.rollout_info_c(task.demo_theta(), task.tau_values)
    return jax.tree.map(np.asarray, info)


def test_grid_and_constants(task):
    g = task.tau_values
    assert g.shape == (21, 2) and g.dtype == np.float32
    np.testing.assert_array_equal(np.unique(g[:, 0]), np.arange(120, 241, 20))
    np.testing.assert_array_equal(np.unique(g[:, 1]), [135, 145, 155])
    np.testing.assert_array_equal(g[:3], [[120, 135], [120, 145], [120, 155]])
    np.testing.assert_array_equal(task.tau_low, [120, 135])
    np.testing.assert_array_equal(task.tau_high, [240, 155])
    np.testing.assert_array_equal(task.tau0, [180, 145])
    assert task.n_params == 60 and task.name == "basketball2d"
    hoop = task.world(np.array([200.0, 150.0])).hoop
    np.testing.assert_allclose(hoop, [2.0, 0.0, 1.5])
    hoop_jax = jax.jit(lambda t: task.world(t).hoop)(jnp.array([200.0, 150.0]))
    np.testing.assert_allclose(hoop_jax, [2.0, 0.0, 1.5], rtol=1e-6)


def test_constructor_and_inputs_are_checked(task):
    with pytest.raises(ValueError, match="heights must be >= 135"):
        Basketball2D(heights=(125.0, 135.0))
    with pytest.raises(ValueError, match="tau0 must be a point of the grid"):
        Basketball2D(tau0=(190.0, 145.0))
    with pytest.raises(ValueError, match="at least two distances"):
        Basketball2D(distances=(180.0,))
    with pytest.raises(ValueError, match=r"shape \(B, 2\)"):
        task.rollout_c(task.demo_theta(), 180.0)
    with pytest.raises(ValueError, match="must lie in"):
        task.rollout_c(task.demo_theta(), [180.0, 170.0])


def test_lowest_row_is_the_1d_task(task, demo_c):
    """At height 135 cm (the 1-D task's hoop height) every world is the 1-D
    task's world: the demo scores the same to float rounding."""
    one = Basketball()
    taus = np.arange(120.0, 241.0, 20.0)
    ref = jax.tree.map(np.asarray, one.rollout_info_c(one.demo_theta(), taus))
    row = task.tau_values[:, 1] == 135.0
    np.testing.assert_allclose(
        demo_c.result.distance[row], ref.result.distance, atol=1e-6
    )
    np.testing.assert_allclose(demo_c.sum_abs_vel[row], ref.sum_abs_vel, rtol=1e-6)


def test_demo_over_the_grid(task, demo_c):
    """The demo goes in somewhere on the grid, misses tau0 by 0.3-0.5 m, and
    a higher hoop at the same distance is reached later in the flight, so
    farther than the demo's crossing the miss grows with height."""
    r = demo_c.result
    assert np.all(np.isfinite(r.reward_lin)) and not np.any(r.diverged)
    assert np.all(demo_c.crossed)  # the demo's apex (1.62 m) is above every hoop
    k0 = int(np.flatnonzero(np.all(task.tau_values == task.tau0, axis=1))[0])
    assert 0.3 < r.distance[k0] < 0.5 and not r.success[k0]
    assert 1 <= r.success.sum() <= 4
    d = r.distance.reshape(7, 3)  # (distance, height)
    assert np.all(np.diff(d[3:], axis=1) > 0)  # 180..240 cm: higher misses more


def test_c_backend_under_jit_and_vmap(task):
    """CTask.evaluate with (B, 2) task parameters, jitted and vmapped (the
    callback gets a (2, B, 2) batch), equals the eager rollout."""
    ct = make_task("basketball2d", backend="c")
    taus = jnp.asarray(task.tau_values[[0, 10, 20, 5]]).reshape(2, 2, 2)
    th = jnp.tile(jnp.asarray(task.demo_theta()), (2, 2, 1))
    got = jax.jit(jax.vmap(ct.evaluate))(th, taus)
    ref = task.rollout_c(np.asarray(th).reshape(4, -1), np.asarray(taus).reshape(4, 2))
    np.testing.assert_allclose(
        np.asarray(got.distance).reshape(-1), ref.distance, rtol=1e-6
    )


@pytest.mark.slow
def test_mjx_matches_mujoco_c_in_two_dimensions():
    """MJX (the hoop's 2-D body_pos per world) against MuJoCo C: the demo's
    crossing point within 5 mm (as the 1-D test at tau0), at worlds of all
    three heights where the ball clears the rim (d > 0.2 m or through the
    middle). A throw that grazes the rim is chaotic: at (120, 155) cm
    (d = 0.18 m, the ball brushes the near rim) MJX's float32 contact gave a
    5.6 mm lateral kick that float64 MuJoCo C did not."""
    t = Basketball2D(batch_mode="map")
    taus = np.array([[120, 135], [140, 145], [180, 145], [240, 135], [240, 155]])
    th = np.tile(t.demo_theta(), (len(taus), 1))
    mjx = jax.tree.map(np.asarray, t.rollout_info(th, taus))
    c = jax.tree.map(np.asarray, t.rollout_info_c(th, taus))
    np.testing.assert_array_equal(mjx.result.success, c.result.success)
    np.testing.assert_allclose(mjx.crossing, c.crossing, atol=5e-3)
    np.testing.assert_allclose(mjx.result.distance, c.result.distance, atol=5e-3)
