"""What the two LWR4+ tasks share: setup, the demo, the servo, the three stages.

A task's evaluation is plan -> physics -> score (``physics`` module doc). A
subclass provides, for one world:

- ``plan(theta) -> Plan``: servo targets (``servo_targets``) and a plan
  diagnostic named by ``plan_diagnostic`` (the IK error or the joint-limit
  excess), pure JAX;
- ``world(tau) -> World``: the task parameter in SI units (``to_si``), the one
  unit conversion of the task;
- ``model_fields(world)`` and ``initial_state(world) -> (qpos, qvel)``: plain
  arithmetic, run on JAX arrays (MJX) and on numpy arrays (MuJoCo C);
- ``score(trajectory, world, plan) -> info``: rewards and success from the
  recorded ``physics.Trajectory``, pure JAX.

``ArmTask`` runs them with MJX (``evaluate``, ``rollout``, ``*_info``) or
MuJoCo C (``evaluate_info_c`` through ``jax.pure_callback``; ``rollout_c``
eagerly); neither physics stage calls into the other. Its options are a
``config.ArmConfig`` (each task's config extends it). What tools need beyond
the three stages (one physics stage alone, the control sequences, the cached C
models) is in ``aicsm_jax.tasks.inspect``.
"""

from __future__ import annotations

import copy
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import batching, dmp
from aicsm_jax._types import Array
from aicsm_jax.tasks import scene
from aicsm_jax.tasks.base import RolloutResult, check_inputs
from aicsm_jax.tasks.physics import CPhysics, MJXPhysics, Plan, Trajectory
from aicsm_jax.tasks.task_config import ArmConfig


def ids(m: mujoco.MjModel, kind, names) -> np.ndarray:
    """The ids of the named objects of one kind."""
    return np.array([mujoco.mj_name2id(m, kind, n) for n in names])


def _moved(name: str):
    """A deprecated method that calls ``aicsm_jax.tasks.inspect.<name>``: the
    inspection entry points left the class, code outside this package may
    still call them on a task (docs of earlier releases named them)."""

    def method(self, *args, **kwargs):
        from aicsm_jax.tasks import inspect

        warnings.warn(
            f"task.{name}(...) is deprecated; use "
            f"aicsm_jax.tasks.inspect.{name}(task, ...)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(inspect, name)(self, *args, **kwargs)

    method.__name__ = method.__qualname__ = name
    method.__doc__ = f"Deprecated: ``aicsm_jax.tasks.inspect.{name}(task, ...)``."
    return method


class ArmTask:
    """Base of :class:`BallInCup` and :class:`Basketball` (see module doc)."""

    plan_diagnostic = "plan_diagnostic"
    units_per_si = 100.0  # task units (cm) per SI unit (m)
    tau_dim = 0  # 0: tau is a scalar; k: a (k,) vector (tau_values (K, k))

    def _setup(
        self,
        m: mujoco.MjModel,
        horizon: float,
        control_dt: float,
        batch_mode: batching.BatchMode,
        map_batch_size: int | None,
        planar_joints: tuple[str, ...],
        physics: dict | None = None,
    ) -> None:
        """``_setup_config`` from loose options (what a user task on the arm,
        e.g. examples/reach_task.py, calls)."""
        cfg = ArmConfig(
            horizon=horizon,
            batch_mode=batch_mode,
            map_batch_size=map_batch_size,
            physics=physics,
        )
        self._setup_config(m, cfg, control_dt, planar_joints)

    def _setup_config(
        self,
        m: mujoco.MjModel,
        cfg: ArmConfig,
        control_dt: float,
        planar_joints: tuple[str, ...],
    ) -> None:
        """Checks the options and reads what both tasks need from the model.

        ``cfg.physics`` (with ``cfg.impl``) overrides solver options of the scene
        (``scene.PHYSICS_KEYS``) for MJX and MuJoCo C alike; ``m`` is copied
        first when it is given.
        """
        self.task_config = cfg
        horizon = cfg.horizon
        batch_mode = cfg.batch_mode
        map_batch_size = cfg.map_batch_size
        physics = cfg.physics_overrides()
        if not (np.isfinite(horizon) and horizon >= 2 * control_dt):
            raise ValueError(f"horizon must be >= {2 * control_dt} s, got {horizon}")
        self.physics = scene.check_physics(physics)
        if self.physics:
            m = copy.deepcopy(m)  # load_model's models are cached and shared
            scene.apply_physics(m, self.physics)
        self._scan_unroll = int(self.physics.get("scan_unroll", 1))
        self.horizon = float(horizon)
        self.batch_mode = batch_mode
        self.map_batch_size = map_batch_size
        self.control_dt = control_dt
        self.n_control = round(horizon / control_dt)
        self.mj_model = m
        self.n_substeps = round(control_dt / m.opt.timestep)
        if abs(self.n_substeps * m.opt.timestep - control_dt) > 1e-9:
            raise ValueError(
                f"the control period {control_dt} s must be a multiple of the "
                f"timestep {m.opt.timestep} s"
            )
        jnt = mujoco.mjtObj.mjOBJ_JOINT
        arm_j = ids(m, jnt, scene.ARM_JOINTS)
        plan_j = ids(m, jnt, planar_joints)
        self._arm_vadr = m.jnt_dofadr[arm_j]
        self._plan_joints = plan_j
        self._plan_qadr = m.jnt_qposadr[plan_j]
        act = ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, planar_joints)
        self._plan_act = act
        # Position servo: force = kp (ctrl - q) - kv qd. Commanding
        # q* + (kv / kp) qd* turns it into kp (q* - q) + kv (qd* - qd): velocity
        # feed-forward, so the arm follows the plan without a velocity lag.
        kp = m.actuator_gainprm[act, 0]
        kv = -m.actuator_biasprm[act, 2]
        self._kv_over_kp = kv / kp

    def _fit_demo(self, demo: np.ndarray) -> None:
        """Fits the task's DMPs (20 kernels per DoF) to a demo (T, n_dof)."""
        self._demo = demo
        self._dmp_cfg = dmp.DMPConfig(
            n_dof=demo.shape[1], n_basis=20, n_steps=self.n_control, dt=self.control_dt
        )
        self._dmp_params = dmp.fit(
            self._dmp_cfg, jnp.asarray(demo, jnp.float32), self.control_dt
        )
        self._theta_demo = np.asarray(dmp.theta_of(self._dmp_params), np.float32)

    def _set_home(self, q_plan: np.ndarray) -> None:
        """Holds every servo at 0 and the planned joints at q_plan between plans."""
        self._ctrl_home = np.zeros(self.mj_model.nu)
        self._ctrl_home[self._plan_act] = np.asarray(q_plan, float)

    def _finish_setup(self) -> None:
        """Builds both physics stages and the jitted entry points (after the
        subclass's setup)."""
        mjx_opts = {k: self.physics[k] for k in scene.MJX_KEYS if k in self.physics}
        mjx_opts.pop("scan_unroll", None)
        self._mjx = MJXPhysics(
            self.mj_model, self.n_substeps, self._scan_unroll, **mjx_opts
        )
        self._c = CPhysics(
            self.mj_model,
            self.n_substeps,
            self.world,
            self.model_fields,
            self.initial_state,
            tau_dim=self.tau_dim,
        )
        self._info_jit = jax.jit(self.evaluate_info)
        self._trajectory_jit = jax.jit(lambda th, ta: self._one_world(th, ta)[1])
        self._plan_batch = jax.jit(jax.vmap(self.plan))
        self._score_batch = jax.jit(
            jax.vmap(lambda traj, tau, plan: self.score(traj, self.world(tau), plan))
        )

    # ------------------------------------------------------ the plan, shared

    def to_si(self, tau):
        """tau in SI units (m) from task units (cm); numpy or JAX."""
        return tau / self.units_per_si

    def demo_theta(self) -> np.ndarray:
        """(n_params,) DMP weights fitted to the scripted demonstration."""
        return self._theta_demo.copy()

    def demo_trajectory(self) -> np.ndarray:
        """(T, n_dof) the scripted demonstration the DMPs were fitted to."""
        return self._demo.copy()

    def dmp_path(self, theta: Array) -> Array:
        """(n_control, n_dof) the DMP's path for one theta (unclipped)."""
        return dmp.rollout(self._dmp_cfg, dmp.with_theta(self._dmp_params, theta)).y

    def servo_targets(self, q: Array, qd: Array) -> Array:
        """(T, nu) actuator targets for joint targets q, qd (T, 3) of the planned
        joints (velocity feed-forward, see ``_setup``), the rest held at home,
        clipped to the actuators' control range."""
        u = q + jnp.asarray(self._kv_over_kp, q.dtype) * qd
        ctrl = jnp.broadcast_to(
            jnp.asarray(self._ctrl_home, q.dtype), (q.shape[0], self.mj_model.nu)
        )
        ctrl = ctrl.at[:, self._plan_act].set(u)
        lo = jnp.asarray(self.mj_model.actuator_ctrlrange[:, 0], q.dtype)
        hi = jnp.asarray(self.mj_model.actuator_ctrlrange[:, 1], q.dtype)
        return jnp.clip(ctrl, lo, hi)

    def initial_qpos(self, tau: float) -> np.ndarray:
        """(nq,) qpos at t = 0 for tau (task units), as both physics stages use it."""
        qpos, _ = self.initial_state(self.world(np.float32(tau)))
        return np.asarray(qpos, float)

    # -------------------------------------------------------------- MJX path

    def _one_world(self, theta: Array, tau: Array) -> tuple:
        """(info, Trajectory) of one world simulated by MJX."""
        plan = self.plan(theta)
        world = self.world(tau)
        traj = self._mjx.run(
            plan.ctrl, self.model_fields(world), *self.initial_state(world)
        )
        return self.score(traj, world, plan), traj

    def evaluate_info(self, thetas: Array, taus: Array):
        """Pure, jittable: (B, P) policies and (B,) task parameters -> info."""
        return self.evaluate_record(thetas, taus)[0]

    def evaluate_record(self, thetas: Array, taus: Array):
        """Pure, jittable: ``evaluate_info`` and the MJX ``Trajectory`` (B, T, ...)."""
        self._mjx.reserve(int(np.prod(np.shape(taus)[: np.ndim(taus) - self.tau_dim])))
        return batching.batch_map(
            lambda xs: self._one_world(*xs),
            (thetas, taus),
            self.batch_mode,
            self.map_batch_size,
        )

    def evaluate(self, thetas: Array, taus: Array) -> RolloutResult:
        """Pure, jittable: (B, P) policies, (B,) task parameters -> result.

        One compiled call for the whole batch. Inputs are not checked (use
        ``rollout``): a tau outside the task's range (e.g. -10 cm) is simulated
        and scored as given, and may report success.
        """
        return self.evaluate_info(thetas, taus).result

    def rollout(self, thetas, taus) -> RolloutResult:
        """Eager: checks shapes and ranges (ValueError), then runs ``evaluate``."""
        return self.rollout_info(thetas, taus).result

    def rollout_info(self, thetas, taus):
        """Eager ``evaluate_info`` with the checks of ``rollout``."""
        thetas, taus = check_inputs(self, thetas, taus)
        return self._info_jit(jnp.asarray(thetas), jnp.asarray(taus))

    # --------------------------------------------------------- MuJoCo C path

    def evaluate_info_c(self, thetas: Array, taus: Array):
        """Pure (to JAX): like ``evaluate_info``, simulated by MuJoCo C.

        The plan and the score are traced into the calling program; only the
        physics runs in the callback (``CPhysics.run``), one call per batch.
        """
        plan = jax.vmap(self.plan)(thetas)
        traj = self._c.run(plan.ctrl, taus)
        return jax.vmap(self.score)(traj, jax.vmap(self.world)(taus), plan)

    def c_model(self, tau: float) -> mujoco.MjModel:
        """A MuJoCo C model for tau (task units); cached per rounded tau (LRU)."""
        return self._c.model(tau)

    def rollout_info_c(self, thetas, taus):
        """Like ``rollout_info`` but simulated by MuJoCo C (fast on a CPU)."""
        thetas, taus = check_inputs(self, thetas, taus)
        plan = self._plan_batch(jnp.asarray(thetas))
        traj = self._c._callback(np.asarray(plan.ctrl, float), taus)
        return self._score_batch(traj, jnp.asarray(taus), plan)

    def rollout_c(self, thetas, taus) -> RolloutResult:
        """Like ``rollout`` but simulated by MuJoCo C."""
        return self.rollout_info_c(thetas, taus).result

    def qpos_trajectory(self, theta, tau: float) -> np.ndarray:
        """(T + 1, nq) MuJoCo C qpos at t = 0 and every control step, for rendering.

        Render it with ``c_model(tau)``, whose per-world fields are tau's.
        """
        thetas, taus = check_inputs(self, theta, tau)
        plan = self._plan_batch(jnp.asarray(thetas))
        qpos = self._c.simulate(np.asarray(plan.ctrl, float), taus, None).qpos
        return np.concatenate([self.initial_qpos(tau)[None], qpos[0]])

    # ---------------------------------- moved to aicsm_jax.tasks.inspect

    physics_mjx = _moved("physics_mjx")
    trajectory_mjx = _moved("trajectory_mjx")
    physics_c = _moved("physics_c")
    initial_state_c = _moved("initial_state_c")
    controls = _moved("controls")
    simulate_ctrl_c = _moved("simulate_ctrl_c")
    simulate_c = _moved("simulate_c")

    # ------------------------------------------------ what a subclass provides

    def plan(self, theta: Array) -> Plan:
        raise NotImplementedError

    def world(self, tau):
        raise NotImplementedError

    def model_fields(self, world) -> dict:
        raise NotImplementedError

    def initial_state(self, world) -> tuple:
        raise NotImplementedError

    def score(self, traj: Trajectory, world, plan: Plan):
        raise NotImplementedError
