"""A user task: the LWR4+ arm reaches with a pointer for a target tau cm ahead.

An example of the task protocol (``aicsm_jax.tasks.protocol``) on the package's
arm machinery (``aicsm_jax.tasks.arm_task.ArmTask``: plan -> physics, MJX or
MuJoCo C -> score), with a scene of its own composed by MjSpec: the shared arm
of ``scenes/lwr4.xml``, a 15 cm pointer on its flange, a target sphere and a
position sensor on the pointer's tip.

- tau: the target's x in front of the robot base, 40..70 cm in steps of 5 cm,
  at height TARGET_Z; tau0 = 55 cm.
- policy: DMPs of 20 kernels for A2, A4, A6 (60 parameters), fitted to a
  minimum-jerk reach whose tip passes 5.6 cm from the target at tau0.
- reward (the form of eqs. 41/44): d = the tip's closest approach to the
  target over the episode plus 0.5 m per rad the DMP leaves the joint range (m),
  sum v = the sum of |joint velocities| over the control steps; success: d < 2 cm.

Run it from the repository root (``examples`` is found from the current folder):

    aicsm-jax run --task examples.reach_task:make_task --backend c \\
        --seeds 2 --updates 12 --out runs/reach

or from Python: ``run_study(StudySpec(task=make_task(backend="c"), ...))``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import dmp
from aicsm_jax._types import Array
from aicsm_jax.tasks.arm_task import ArmTask
from aicsm_jax.tasks.base import RolloutResult, scored
from aicsm_jax.tasks.c_backend import CTask
from aicsm_jax.tasks.physics import Plan, Trajectory
from aicsm_jax.tasks.scene import scene_path

PLANAR_JOINTS = ("A2", "A4", "A6")  # turn about y: the tip moves in the x-z plane
CONTROL_DT = 0.01  # s
HORIZON = 1.0  # s: the 0.8 s reach and 0.2 s to settle
TARGET_Z = 0.35  # m
POINTER = 0.15  # m beyond the flange
SUCCESS_DISTANCE = 0.02  # m
LIMIT_PENALTY = 0.5  # m per rad of joint-range excess
EXPLORATION_RAD = 0.01  # rad: the largest path change of one exploration std
DEMO_START, DEMO_END = (0.0, 0.3, 0.3), (0.23, 1.58, 1.2)  # rad, A2 A4 A6
DEMO_TIME = 0.8  # s


def build_model() -> mujoco.MjModel:
    """The arm of scenes/lwr4.xml with the pointer, the target and a tip sensor."""
    spec = mujoco.MjSpec.from_file(str(scene_path("lwr4.xml")))
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    tip, free = [0.0, 0.0, 0.018 + POINTER], {"contype": 0, "conaffinity": 0}
    link7 = spec.body("link7")  # the flange site is 18 mm up link7
    geom = mujoco.mjtGeom
    pointer = link7.add_geom(type=geom.mjGEOM_CAPSULE, fromto=[0, 0, 0.018, *tip])
    pointer.size, pointer.contype, pointer.conaffinity = [0.008, 0, 0], 0, 0
    link7.add_site(name="tip", pos=tip, size=[0.01, 0, 0])
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1])
    target = spec.worldbody.add_body(name="target", pos=[0.55, 0, TARGET_Z])
    target.add_geom(type=geom.mjGEOM_SPHERE, size=[0.02, 0, 0], **free)
    spec.add_sensor(
        name="tip",
        type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname="tip",
    )
    return spec.compile()


def demo_trajectory(dt: float = CONTROL_DT) -> np.ndarray:
    """(T, 3) a minimum-jerk path of A2, A4, A6 from DEMO_START to DEMO_END."""
    s = np.clip(np.arange(round(DEMO_TIME / dt) + 1) * dt / DEMO_TIME, 0, 1)
    s = (s**3 * (10 - 15 * s + 6 * s**2))[:, None]
    return np.asarray(DEMO_START) + (np.subtract(DEMO_END, DEMO_START)) * s


class ReachInfo(NamedTuple):
    result: RolloutResult  # (B,) fields, what the learners use
    t_closest: Array  # (B,) when the tip came closest to the target, s


class Reach(ArmTask):
    """Reaching over the target's x (module doc); ``make_task`` builds it."""

    name, units, n_params = "reach", "cm", 60
    tau_low, tau_high, tau0 = 40.0, 70.0, 55.0

    def __init__(self, horizon=HORIZON, batch_mode="auto", physics=None):
        m = build_model()
        self._setup(m, horizon, CONTROL_DT, batch_mode, None, PLANAR_JOINTS, physics)
        self.tau_values = np.arange(40.0, 71.0, 5.0, dtype=np.float32)
        self._target = m.body("target").id
        self._q_low, self._q_high = m.jnt_range[self._plan_joints].T.copy()
        self._fit_demo(demo_trajectory())
        self._set_home(y0 := np.asarray(self._dmp_params.y0, float))
        self._qpos0 = np.zeros(m.nq)
        self._qpos0[self._plan_qadr] = y0
        self._finish_setup()

    def config(self) -> dict:
        """What a study's spec records of this task (its fingerprint)."""
        return {"horizon": self.horizon, "physics": self.physics}

    def exploration_std(self) -> np.ndarray:
        """(60,) per weight: one std moves its joint's path by EXPLORATION_RAD."""
        jac = jax.jacfwd(self.dmp_path)(jnp.asarray(self._theta_demo))  # (T, 3, 60)
        dof = np.repeat(np.arange(3), 20)
        reach = np.abs(np.asarray(jac)).max(axis=0)[dof, np.arange(60)]
        return EXPLORATION_RAD / np.maximum(reach, 1e-3 * reach.max(), dtype=np.float32)

    def plan(self, theta) -> Plan:
        tr = dmp.rollout(self._dmp_cfg, dmp.with_theta(self._dmp_params, theta))
        ok = jnp.all(jnp.isfinite(tr.y)) & jnp.all(jnp.isfinite(tr.yd))
        y = jnp.where(ok, tr.y, jnp.asarray(self._dmp_params.y0, tr.y.dtype))
        lo, hi = jnp.asarray(self._q_low, y.dtype), jnp.asarray(self._q_high, y.dtype)
        excess = jnp.max(jnp.maximum(jnp.maximum(y - hi, lo - y), 0.0))
        yd = jnp.where(ok & (y > lo) & (y < hi), tr.yd, 0.0)
        return Plan(self.servo_targets(jnp.clip(y, lo, hi), yd), excess, ok)

    def world(self, tau):
        """(3,) the target's position for tau (cm), m; numpy or JAX."""
        return np.array([1.0, 0, 0]) * self.to_si(tau) + np.array([0, 0, TARGET_Z])

    def model_fields(self, world) -> dict:
        return {"body_pos": (self._target, world)}

    def initial_state(self, world):
        return self._qpos0, np.zeros(self.mj_model.nv)

    def score(self, traj: Trajectory, world, plan: Plan) -> ReachInfo:
        gaps = jnp.sqrt(jnp.sum((traj.sensordata[:, :3] - world) ** 2, axis=1))
        d = jnp.min(gaps) + LIMIT_PENALTY * plan.diagnostic  # closest approach
        v = jnp.abs(traj.qvel[:, self._arm_vadr])
        bad = ~jnp.all(jnp.isfinite(v)) | (jnp.max(v) > 100.0)
        result = scored(d, jnp.sum(v), bad, plan.ok, d < SUCCESS_DISTANCE, cap=True)
        return ReachInfo(result, jnp.argmin(gaps) * CONTROL_DT)


def make_task(horizon=HORIZON, backend="mjx", physics=None, batch_mode="auto"):
    """The factory of ``--task examples.reach_task:make_task`` (the task flags)."""
    task = Reach(horizon, batch_mode, physics)
    return CTask(task) if backend == "c" else task
