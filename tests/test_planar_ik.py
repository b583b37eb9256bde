"""Tests of aicsm_jax.tasks.planar_ik: exact IK, its clamps, MuJoCo's kinematics."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from aicsm_jax.tasks import ball_in_cup, planar_ik, scene
from aicsm_jax.tasks.arm_task import ids

ARM = planar_ik.PlanarArm(
    base=(0.0, 0.3), lengths=(0.4, 0.39, 0.2), q_low=(-2.0,) * 3, q_high=(2.0,) * 3
)


def _wrist(arm, q):
    """(2,) the wrist (joint 3) of a pose, from the base along the first two links."""
    l1, l2, _ = arm.lengths
    a1, a2 = q[0], q[0] + q[1]
    return np.array(arm.base) + [
        l1 * np.sin(a1) + l2 * np.sin(a2),
        l1 * np.cos(a1) + l2 * np.cos(a2),
    ]


def _reachable_targets(arm, n, seed=0):
    """Tool points and angles of random poses well inside the limits (elbow +1)."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(-1.5, 1.5, size=(n, 3)).astype(np.float32)
    qs[:, 1] = rng.uniform(0.3, 1.8, size=n)  # the elbow branch arm.elbow = +1
    p, phi = jax.vmap(planar_ik.forward, in_axes=(None, 0))(arm, jnp.asarray(qs))
    return qs, p, phi


def test_forward_of_the_solution_reproduces_the_target():
    qs, p, phi = _reachable_targets(ARM, 50)
    ik = jax.vmap(planar_ik.inverse, in_axes=(None, 0, 0))(ARM, p, phi)
    ok = np.asarray(ik.reachable)
    assert ok.sum() >= 40  # a wrapped q3 can leave [-2, 2]: those are clipped
    p_ik, phi_ik = jax.vmap(planar_ik.forward, in_axes=(None, 0))(ARM, ik.q)
    np.testing.assert_allclose(np.asarray(p_ik)[ok], np.asarray(p)[ok], atol=1e-5)
    d_phi = np.asarray(phi_ik - phi)[ok]
    np.testing.assert_allclose(np.sin(d_phi), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.cos(d_phi), 1.0, atol=1e-5)
    assert np.all(np.asarray(ik.pos_error)[ok] < 1e-5)
    assert np.all(np.asarray(ik.ang_error)[ok] < 1e-5)
    # The exact solution is the pose the target came from.
    np.testing.assert_allclose(np.asarray(ik.q)[ok], qs[ok], atol=2e-3)


def test_eager_jit_and_vmap_agree():
    _, p, phi = _reachable_targets(ARM, 4)
    batch = jax.vmap(planar_ik.inverse, in_axes=(None, 0, 0))(ARM, p, phi)
    eager = planar_ik.inverse(ARM, p[1], phi[1])
    jitted = jax.jit(planar_ik.inverse, static_argnums=0)(ARM, p[1], phi[1])
    for r in (eager, jitted):
        np.testing.assert_allclose(r.q, batch.q[1], atol=1e-6)
        assert bool(r.reachable) == bool(batch.reachable[1])


def test_far_target_is_clamped_onto_the_outer_workspace_circle():
    far = jnp.array([2.0, 1.3])  # 2.2 m from the base: beyond l1 + l2 + l3
    r = planar_ik.inverse(ARM, far, 0.0)
    assert not bool(r.reachable)
    q = np.asarray(r.q)
    assert np.all(q >= np.asarray(ARM.q_low)) and np.all(q <= np.asarray(ARM.q_high))
    # The wrist stops on the outer circle, in the direction of the wanted wrist.
    w = _wrist(ARM, q) - np.array(ARM.base)
    want = np.asarray(far) - [0.0, ARM.lengths[2]] - np.array(ARM.base)
    assert np.linalg.norm(w) == pytest.approx(ARM.r_max, abs=1e-5)
    np.testing.assert_allclose(
        w / np.linalg.norm(w), want / np.linalg.norm(want), atol=1e-5
    )
    # The reported error is the distance actually left.
    p, _ = planar_ik.forward(ARM, r.q)
    err = np.linalg.norm(np.asarray(p) - np.asarray(far))
    assert float(r.pos_error) == pytest.approx(err, rel=1e-5)
    assert err == pytest.approx(np.linalg.norm(want) - ARM.r_max, abs=1e-4)


def test_near_target_is_clamped_onto_the_inner_circle():
    # Joints free over a full turn, so only the workspace clamps.
    free = planar_ik.PlanarArm(
        base=ARM.base, lengths=ARM.lengths, q_low=(-3.1416,) * 3, q_high=(3.1416,) * 3
    )
    # A wrist 5 mm from the base: inside |l1 - l2| + margin = 11 mm.
    near = jnp.array(free.base) + jnp.array([0.005, free.lengths[2]])
    r = planar_ik.inverse(free, near, 0.0)
    assert not bool(r.reachable)
    w = _wrist(free, np.asarray(r.q)) - np.array(free.base)
    assert np.linalg.norm(w) == pytest.approx(free.r_min, abs=1e-5)
    assert float(r.pos_error) == pytest.approx(free.r_min - 0.005, abs=1e-5)
    assert float(r.ang_error) < 1e-5  # the orientation is kept


def test_joint_limits_clip_and_flag():
    tight = planar_ik.PlanarArm(
        base=ARM.base,
        lengths=ARM.lengths,
        q_low=(-0.5, 0.0, -3.0),
        q_high=(0.5, 3.0, 3.0),
    )
    # A pose with q1 = 1.2 (beyond 0.5): inside the workspace, outside the limits.
    p, phi = planar_ik.forward(tight, jnp.array([1.2, 0.6, -1.0]))
    r = planar_ik.inverse(tight, p, phi)
    assert not bool(r.reachable)
    assert float(r.q[0]) == pytest.approx(0.5)  # clipped to the limit exactly
    assert float(r.pos_error) > 0.05
    p_r, _ = planar_ik.forward(tight, r.q)
    assert float(r.pos_error) == pytest.approx(
        float(jnp.linalg.norm(p_r - p)), rel=1e-5
    )


@pytest.mark.parametrize(
    "kw",
    [
        {"lengths": (0.4, -0.1, 0.1)},
        {"lengths": (0.4, 0.3)},
        {"q_low": (1.0, -1.0, -1.0)},
        {"elbow": 0},
        {"margin": 0.5},
    ],
)
def test_bad_geometry_is_refused(kw):
    args = {
        "base": (0, 0),
        "lengths": (0.4, 0.3, 0.1),
        "q_low": (-1,) * 3,
        "q_high": (1,) * 3,
    }
    with pytest.raises(ValueError):
        planar_ik.PlanarArm(**{**args, **kw})


def test_matches_mujoco_on_the_ball_in_cup_arm():
    """FK of the arm measured from the scene is MuJoCo's rim site, and IK inverts it."""
    m = scene.load_model(
        ball_in_cup.WORLD_FILE, ball_in_cup.TOOL_FILE, ball_in_cup.TOOL_BODY
    )
    arm = ball_in_cup.BallInCup._planar_arm(m)
    qadr = m.jnt_qposadr[ids(m, mujoco.mjtObj.mjOBJ_JOINT, ball_in_cup.PLANAR_JOINTS)]
    d = mujoco.MjData(m)
    qs, p_fk, phi = _reachable_targets(arm, 20)
    p_mj = []
    for q in qs:
        d.qpos[:] = 0
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        p_mj.append(d.site("cup_rim").xpos[[0, 2]].copy())
    np.testing.assert_allclose(p_fk, np.array(p_mj, np.float32), atol=1e-5)
    ik = jax.vmap(planar_ik.inverse, in_axes=(None, 0, 0))(arm, p_fk, phi)
    ok = np.asarray(ik.reachable)
    assert ok.sum() >= 10
    np.testing.assert_allclose(np.asarray(ik.q)[ok], qs[ok], atol=2e-3)
