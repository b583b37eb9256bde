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
MuJoCo C (``evaluate_info_c`` through ``jax.pure_callback``; ``rollout_c``,
``simulate_c`` eagerly); neither physics stage calls into the other.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from aicsm_jax import batching, dmp
from aicsm_jax._types import Array
from aicsm_jax.tasks import scene
from aicsm_jax.tasks.base import RolloutResult, check_inputs
from aicsm_jax.tasks.physics import CPhysics, MJXPhysics, Plan, Trajectory


def ids(m: mujoco.MjModel, kind, names) -> np.ndarray:
    """The ids of the named objects of one kind."""
    return np.array([mujoco.mj_name2id(m, kind, n) for n in names])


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
        """Checks the options and reads what both tasks need from the model.

        ``physics`` overrides solver options of the scene (``scene.PHYSICS_KEYS``)
        for MJX and MuJoCo C alike; ``m`` is copied first when it is given.
        """
        if not (np.isfinite(horizon) and horizon >= 2 * control_dt):
            raise ValueError(f"horizon must be >= {2 * control_dt} s, got {horizon}")
        batching.resolve(batch_mode)  # raises on a bad mode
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
        self._arm_qadr = m.jnt_qposadr[arm_j]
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

    def physics_mjx(self, ctrl: Array, taus: Array) -> Trajectory:
        """Pure, jittable: the MJX physics stage alone (no plan, no score) for
        ctrl (B, T, nu) and taus (B,) or (B, k), every world in one vmap; the
        counterpart of ``physics_c`` for benchmarks and parity checks."""
        self._mjx.reserve(ctrl.shape[0])

        def one(u, tau):
            world = self.world(tau)
            return self._mjx.run(
                u, self.model_fields(world), *self.initial_state(world)
            )

        return jax.vmap(one)(ctrl, taus)

    def trajectory_mjx(self, theta, tau: float) -> dict:
        """MJX run of one policy: numpy ``qpos`` (T, nq), ``qvel`` (T, nv) and
        ``sensordata`` (T, ns) after every control period, as ``simulate_c``."""
        thetas, taus = check_inputs(self, theta, tau)
        traj = self._trajectory_jit(jnp.asarray(thetas[0]), jnp.asarray(taus[0]))
        return {k: np.asarray(v) for k, v in traj._asdict().items()}

    # --------------------------------------------------------- MuJoCo C path

    def evaluate_info_c(self, thetas: Array, taus: Array):
        """Pure (to JAX): like ``evaluate_info``, simulated by MuJoCo C.

        The plan and the score are traced into the calling program; only the
        physics runs in the callback (``CPhysics.run``), one call per batch.
        """
        plan = jax.vmap(self.plan)(thetas)
        traj = self._c.run(plan.ctrl, taus)
        return jax.vmap(self.score)(traj, jax.vmap(self.world)(taus), plan)

    @property
    def _c_models(self):
        return self._c.models

    def _c_rollout(self):
        return self._c.rollout

    def c_model(self, tau: float) -> mujoco.MjModel:
        """A MuJoCo C model for tau (task units); cached per rounded tau (LRU)."""
        return self._c.model(tau)

    def initial_state_c(self, tau: float) -> np.ndarray:
        """The full-physics MuJoCo state at t = 0 for tau (a copy of the cached one)."""
        return self._c.rollout.state0(tau).copy()

    def controls(self, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Control sequences of a batch: ctrl (B, T, nu), diagnostic (B,), finite (B,)."""
        thetas, _ = check_inputs(self, thetas, self.tau0)
        plan = self._plan_batch(jnp.asarray(thetas))
        return (
            np.asarray(plan.ctrl, float),
            np.asarray(plan.diagnostic),
            np.asarray(plan.ok),
        )

    def simulate_ctrl_c(self, ctrl, taus, n_threads: int | None = None) -> dict:
        """MuJoCo C rollouts of control sequences ctrl (B, n_control, nu).

        Each control is held for one control period from the task's initial
        state for each tau (task units). Returns numpy ``qpos``, ``qvel`` and
        ``sensordata`` (B, T, n) after every control period.
        """
        return self._c.simulate(ctrl, taus, n_threads)._asdict()

    def simulate_c(self, thetas, taus, n_threads: int | None = None) -> dict:
        """MuJoCo C rollouts (``mujoco.rollout``) of the same plans as ``evaluate``.

        Returns the arrays of ``simulate_ctrl_c`` plus the plan's diagnostic
        (named ``plan_diagnostic``) and ``plan_ok`` (B,).
        """
        thetas, taus = check_inputs(self, thetas, taus)
        ctrl, diag, ok = self.controls(thetas)
        out = self.simulate_ctrl_c(ctrl, taus, n_threads)
        return dict(out, **{self.plan_diagnostic: diag}, plan_ok=ok)

    def physics_c(self, ctrl, taus) -> Trajectory:
        """The MuJoCo C callback's work (numpy in, float32 numpy out, no JAX
        call) for ctrl (..., T, nu) and taus (...)."""
        return self._c._callback(ctrl, taus)

    def rollout_info_c(self, thetas, taus):
        """Like ``rollout_info`` but simulated by MuJoCo C (fast on a CPU)."""
        thetas, taus = check_inputs(self, thetas, taus)
        plan = self._plan_batch(jnp.asarray(thetas))
        traj = self.physics_c(np.asarray(plan.ctrl, float), taus)
        return self._score_batch(traj, jnp.asarray(taus), plan)

    def rollout_c(self, thetas, taus) -> RolloutResult:
        """Like ``rollout`` but simulated by MuJoCo C."""
        return self.rollout_info_c(thetas, taus).result

    def qpos_trajectory(self, theta, tau: float) -> np.ndarray:
        """(T + 1, nq) MuJoCo C qpos at t = 0 and every control step, for rendering.

        Render it with ``c_model(tau)``, whose per-world fields are tau's.
        """
        out = self.simulate_c(theta, tau)
        return np.concatenate([self.initial_qpos(tau)[None], out["qpos"][0]])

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
