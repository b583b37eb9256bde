"""MuJoCo Warp against MuJoCo C on the ball-in-a-cup demo, physics step by step.

Runs the demo (``BallInCup.demo_theta``) at each string length given with
MuJoCo C (``mj_step``, float64) and MuJoCo Warp (``mujoco_warp.step``,
float32, on the Warp device given: "cpu" needs no GPU), from the initial state
and controls of ``tests/test_mjx_parity.py``, and reports for each run:

- the ball and rim distance from MuJoCo C after every control period (the
  parity test's measure), its largest value over the first 0.5 s and over the
  episode, and the first control period where the ball is more than 1e-6,
  1e-4, 1e-3 and 5e-3 m off;
- the first physics step with a ball contact, the steps on which the solver
  used all its iterations and MuJoCo Warp's overflow bits.

Runs: MuJoCo Warp with the scene's settings and with each candidate change
(``WARP_VARIANTS``; ``warp_no_warmstart`` is what MJX-Warp now uses); with
``--mjx-warp`` MJX-Warp itself through MJX's API, with and without
``physics.warp_cold_start``; with ``--mjx`` MJX-JAX; with ``--c-variants``
MuJoCo C against itself (more iterations, another tolerance, no warm start,
float32-rounded or perturbed states); with ``--noisy N`` noisy policies that
touch the cup instead of the demo.

  python scripts/warp_parity.py --taus 37 --c-variants --mjx --per-step
  python scripts/warp_parity.py --taus 29 30 31 32 33 34 35 36 38 39 40 41 42 43 \
      --variants warp warp_iterations_8 warp_no_warmstart
  python scripts/warp_parity.py --noisy 40 --max-contact 6 \
      --variants warp warp_no_warmstart
  python scripts/warp_parity.py --taus 35 37 --variants --mjx-warp
  python scripts/warp_parity.py --taus 37 --step 496
  python scripts/warp_parity.py --device cuda:0 --taus 35 37 \
      --variants warp warp_no_warmstart --mjx-warp --out $OUT/warp_parity.json

On a CPU the first MuJoCo Warp step compiles its kernels (about a minute),
and a 1,250-step run then takes 15-60 s, depending on the load. The section
"MJX-Warp against MuJoCo C" of docs/scenes.md gives the figures.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import copy
import json
import time

import mujoco
import numpy as np

from aicsm_jax.tasks import inspect
from aicsm_jax.tasks.ball_in_cup import BallInCup

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
THRESHOLDS = (1e-6, 1e-4, 1e-3, 5e-3)


def setup(tau: float):
    """The task, its C model for tau, the initial full-physics state and ctrl
    (T, nu)."""
    task = BallInCup(batch_mode="map")
    ctrl = inspect.controls(task, task.demo_theta()[None])[0][0]
    return task, task.c_model(tau), inspect.initial_state_c(task, tau), ctrl


def _ball_geom(m):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball")


def run_c(m, state0, ctrl, n_substeps, perturb=None, round32=False):
    """MuJoCo C: sensordata per control step (T, ns), and per physics step
    the ball-contact count and solver iterations."""
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state0, FULL)
    if perturb is not None:
        d.qpos[:] += perturb
    ball = _ball_geom(m)
    sens, ncon, niter = [], [], []
    for u in ctrl:
        d.ctrl[:] = u
        for _ in range(n_substeps):
            mujoco.mj_step(m, d)
            c = d.contact[: d.ncon]
            ncon.append(int(np.sum((c.geom1 == ball) | (c.geom2 == ball))))
            niter.append(int(d.solver_niter[0]))
            if round32:  # the state as float32 holds it, after every step
                for f in (d.qpos, d.qvel, d.qacc_warmstart, d.act):
                    f[:] = f.astype(np.float32)
        sens.append(d.sensordata.copy())
    return np.array(sens), np.array(ncon), np.array(niter)


def _warp_model(m, opt, warmstart):
    """MuJoCo Warp's model of m on the current Warp device, with ``opt`` and
    ``warmstart`` as ``run_warp`` takes them and overflow warnings off."""
    import mujoco.mjx.third_party.mujoco_warp as mjw
    import warp as wp

    mw = mjw.put_model(m)
    opt = {"tolerance": m.opt.tolerance, **(opt or {})}
    if not warmstart:
        opt["disableflags"] = int(m.opt.disableflags) | int(mjw.DisableBit.WARMSTART)
    for k, v in opt.items():
        cur = getattr(mw.opt, k)
        if isinstance(cur, wp.array):
            cur.fill_(v)
        else:
            setattr(mw.opt, k, type(cur)(v))
    mw.opt.warn_overflow = 0
    return mw


def run_warp(m, state0, ctrl, n_substeps, device="cpu", opt=None, warmstart=True):
    """MuJoCo Warp (one world): sensordata per control step, and per physics
    step the contact count, solver iterations and overflow bits.

    ``opt``: MuJoCo Warp option fields to set after ``put_model`` (e.g.
    ``{"iterations": 8}``); array fields take a scalar. The tolerance is
    MuJoCo C's, as MJX passes it (``mujoco_warp.put_model`` alone raises it
    to at least 1e-6). ``warmstart=False`` sets MuJoCo Warp's
    ``DisableBit.WARMSTART``.
    """
    import mujoco.mjx.third_party.mujoco_warp as mjw
    import warp as wp

    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state0, FULL)
    with wp.ScopedDevice(device):
        mw = _warp_model(m, opt, warmstart)
        dw = mjw.put_data(m, d, nconmax=16, njmax=64)
        sens, ncon, niter, bits = [], [], [], []
        for u in ctrl:
            dw.ctrl.assign(np.asarray(u, np.float32)[None])
            for _ in range(n_substeps):
                mjw.step(mw, dw)
                ncon.append(int(dw.nacon.numpy()[0]))
                niter.append(int(dw.solver_niter.numpy()[0]))
                bits.append(int(dw.overflow.numpy()[0]))
            sens.append(dw.sensordata.numpy()[0].astype(float))
    return np.array(sens), np.array(ncon), np.array(niter), np.array(bits)


def run_mjx_warp(m, state0, ctrl, n_substeps, cold_start=True):
    """MJX-Warp (MuJoCo Warp behind MJX's API, JAX's default device; it runs
    on a CPU too), with the project's model options (``physics.warp_quiet``
    and, unless ``cold_start=False``, ``physics.warp_cold_start``):
    sensordata per control step."""
    import jax
    import jax.numpy as jnp

    from aicsm_jax._mjx import mjx
    from aicsm_jax.tasks import physics

    mx = physics.warp_quiet(mjx.put_model(m, impl="warp"))
    if cold_start:
        mx = physics.warp_cold_start(mx)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state0, FULL)
    dx = mjx.make_data(m, impl="warp", naconmax=16, njmax=64)
    dx = dx.replace(
        qpos=jnp.asarray(d.qpos, jnp.float32), qvel=jnp.asarray(d.qvel, jnp.float32)
    )
    step = jax.jit(mjx.step)
    sens = []
    for u in ctrl:
        dx = dx.replace(ctrl=jnp.asarray(u, jnp.float32))
        for _ in range(n_substeps):
            dx = step(mx, dx)
        sens.append(np.asarray(dx.sensordata, float))
    return np.array(sens)


def run_mjx_jax(task, tau):
    """MJX-JAX (the task's own path), sensordata per control step."""
    sens = inspect.trajectory_mjx(task, task.demo_theta(), tau)["sensordata"]
    return sens.astype(float)


def deviation(sens, sens_c, n_half):
    """The parity test's measure: max ball and rim deviation (m), over the first
    0.5 s and over the whole episode."""
    ball = np.linalg.norm(sens[:, 0:3] - sens_c[:, 0:3], axis=1)
    rim = np.linalg.norm(sens[:, 3:6] - sens_c[:, 3:6], axis=1)
    first = {
        f"{t:g}": (int(np.argmax(ball > t)) if (ball > t).any() else None)
        for t in THRESHOLDS
    }
    return {
        "ball_max_first_0.5s": float(ball[:n_half].max()),
        "rim_max_first_0.5s": float(rim[:n_half].max()),
        "ball_max": float(ball.max()),
        "rim_max": float(rim.max()),
        "ball_argmax_control_step": int(ball.argmax()),
        "first_control_step_ball_dev_over": first,
        "ball_dev_per_control_step": [round(float(x), 7) for x in ball],
    }


def first_contact(ncon):
    k = np.flatnonzero(ncon > 0)
    return int(k[0]) if k.size else None


def c_state_at(m, state0, ctrl, n_substeps, step):
    """MuJoCo C's MjData before physics step ``step`` (0-based) of the run."""
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state0, FULL)
    for k in range(step):
        d.ctrl[:] = ctrl[k // n_substeps]
        mujoco.mj_step(m, d)
    d.ctrl[:] = ctrl[step // n_substeps]
    return d


def warp_one_step(m, d, device="cpu", opt=None, warmstart=True):
    """One MuJoCo Warp step from MjData d: (qvel (nv,), qacc (nv,), niter, bits)."""
    import mujoco.mjx.third_party.mujoco_warp as mjw
    import warp as wp

    with wp.ScopedDevice(device):
        mw = _warp_model(m, opt, warmstart)
        dw = mjw.put_data(m, d, nconmax=16, njmax=64)
        mjw.step(mw, dw)
        return (
            dw.qvel.numpy()[0].astype(float),
            dw.qacc.numpy()[0].astype(float),
            int(dw.solver_niter.numpy()[0]),
            int(dw.overflow.numpy()[0]),
        )


def step_scan(tau, first, last, device):
    """From MuJoCo C's state before each physics step in [first, last), one
    MuJoCo Warp step against one C step: the largest qvel difference (m/s)."""
    task, m, state0, ctrl = setup(tau)
    ns = task.n_substeps
    d = c_state_at(m, state0, ctrl, ns, first)
    rows = []
    for k in range(first, last):
        d.ctrl[:] = ctrl[k // ns]
        qvel_w, _, niter_w, bits = warp_one_step(m, d, device)
        mujoco.mj_step(m, d)
        dv = float(np.abs(qvel_w - d.qvel).max())
        rows.append(
            {
                "step": k,
                "t": round(k * m.opt.timestep, 4),
                "max_dqvel": dv,
                "niter_c": int(d.solver_niter[0]),
                "niter_warp": niter_w,
                "warp_bits": bits,
                "ncon_c": int(d.ncon),
            }
        )
        print(
            f"  step {k} (t = {k * m.opt.timestep:.3f} s): max |dqvel| {dv:.2e} "
            f"m/s, iterations C {d.solver_niter[0]} Warp {niter_w}, "
            f"Warp bits {bits}",
            flush=True,
        )
    return rows


def iteration_table(tau, step, device):
    """At physics step ``step``, the ball's acceleration after each iteration
    limit 1..5: MuJoCo C, MuJoCo Warp from its warm start and with its warm
    start off (the smooth acceleration)."""
    task, m, state0, ctrl = setup(tau)
    d0 = c_state_at(m, state0, ctrl, task.n_substeps, step)
    ball = m.jnt_dofadr[
        [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in ("ball_x", "ball_z")
        ]
    ]
    rows = []
    for it in range(1, 6):
        mi = copy.deepcopy(m)
        mi.opt.iterations = it
        dc = copy.copy(d0)
        mujoco.mj_step(mi, dc)
        row = {
            "iterations": it,
            "c": dc.qacc[ball].tolist(),
            "c_niter": int(dc.solver_niter[0]),
        }
        for name, ws in (("warp_warm_start", True), ("warp_smooth_start", False)):
            _, qacc, niter, _ = warp_one_step(m, d0, device, {"iterations": it}, ws)
            row[name] = qacc[ball].tolist()
            row[name + "_niter"] = niter
        rows.append(row)
        print("  " + "  ".join(f"{k} {v}" for k, v in row.items()), flush=True)
    return rows


WARP_VARIANTS = {
    # name: (MuJoCo Warp option overrides, warm start on)
    "warp": ({}, True),
    "warp_tolerance_1e-6": ({"tolerance": 1e-6}, True),  # mujoco_warp.put_model's
    "warp_ls_iterations_50": ({"ls_iterations": 50}, True),
    "warp_iterations_5": ({"iterations": 5}, True),
    "warp_iterations_8": ({"iterations": 8}, True),
    "warp_no_warmstart": ({}, False),
    "warp_no_warmstart_iterations_8": ({"iterations": 8}, False),
}


def c_variants(m, state0, ctrl, ns):
    """MuJoCo C against itself: other solver settings and perturbed states."""

    def with_opt(**kw):
        mc = copy.deepcopy(m)
        for k, v in kw.items():
            setattr(mc.opt, k, v)
        return mc

    rng = np.random.default_rng(0)
    dq = np.zeros(m.nq)
    ball = m.jnt_qposadr[
        [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in ("ball_x", "ball_z")
        ]
    ]
    dq[ball] = rng.standard_normal(2)
    no_ws = int(m.opt.disableflags) | int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    return {
        "c_iterations_50": run_c(with_opt(iterations=50), state0, ctrl, ns),
        "c_tolerance_1e-6": run_c(with_opt(tolerance=1e-6), state0, ctrl, ns),
        "c_no_warmstart": run_c(with_opt(disableflags=no_ws), state0, ctrl, ns),
        "c_state_round32_every_step": run_c(m, state0, ctrl, ns, round32=True),
        "c_ball_qpos_perturbed_1e-7": run_c(m, state0, ctrl, ns, perturb=1e-7 * dq),
        "c_ball_qpos_perturbed_1e-5": run_c(m, state0, ctrl, ns, perturb=1e-5 * dq),
    }


def noisy_policies(n, seed, max_contact):
    """Up to ``max_contact`` of n policies with the task's exploration noise
    (1x and 3x its std, as scripts/scene_capacity.py) at random string lengths
    whose MuJoCo C run touches the cup: [(tau, ctrl (T, nu))]."""
    task = BallInCup(batch_mode="map")
    rng = np.random.default_rng(seed)
    taus = rng.choice(task.tau_values, size=n).astype(np.float32)
    scale = np.where(np.arange(n) % 2 == 0, 1.0, 3.0)[:, None]
    thetas = (
        task.demo_theta()[None]
        + scale * rng.normal(size=(n, task.n_params)) * task.exploration_std()[None]
    ).astype(np.float32)
    ctrls = inspect.controls(task, thetas)[0]
    picked = []
    for tau, ctrl in zip(taus, ctrls, strict=True):
        m = task.c_model(float(tau))
        _, ncon, _ = run_c(
            m, inspect.initial_state_c(task, float(tau)), ctrl, task.n_substeps
        )
        if (ncon > 0).any():
            picked.append((float(tau), ctrl))
        if len(picked) == max_contact:
            break
    return picked


def one_tau(
    tau,
    device,
    variants,
    with_c_variants,
    with_mjx,
    per_step,
    ctrl=None,
    with_mjx_warp=False,
):
    task, m, state0, demo_ctrl = setup(tau)
    ctrl = demo_ctrl if ctrl is None else ctrl
    ns = task.n_substeps
    n_half = round(0.5 / 0.01)
    sens_c, ncon_c, niter_c = run_c(m, state0, ctrl, ns)
    out = {
        "c": {
            "first_ball_contact_step": first_contact(ncon_c),
            "contact_steps": int((ncon_c > 0).sum()),
            "steps_at_iteration_limit": int((niter_c >= m.opt.iterations).sum()),
            "ball_x_ptp": float(np.ptp(sens_c[:, 0])),
        }
    }

    def record(name, sens, ncon=None, niter=None, bits=None, limit=m.opt.iterations):
        r = deviation(sens, sens_c, n_half)
        if not per_step:
            del r["ball_dev_per_control_step"]
        if ncon is not None:
            r["first_ball_contact_step"] = first_contact(ncon)
            r["contact_steps"] = int((ncon > 0).sum())
            r["steps_at_iteration_limit"] = int((niter >= limit).sum())
            lim = np.flatnonzero(niter >= limit)
            r["first_step_at_iteration_limit"] = int(lim[0]) if lim.size else None
        if bits is not None:
            r["overflow_bits_seen"] = sorted({int(b) for b in np.unique(bits)})
        out[name] = r
        print(
            f"  {tau:g} cm {name}: ball max {r['ball_max'] * 1e3:.4f} mm "
            f"(0.5 s: {r['ball_max_first_0.5s']:.2e} m), rim max "
            f"{r['rim_max'] * 1e3:.4f} mm, first > 1e-4 m at control step "
            f"{r['first_control_step_ball_dev_over']['0.0001']}",
            flush=True,
        )

    for name in variants:
        opt, ws = WARP_VARIANTS[name]
        limit = opt.get("iterations", m.opt.iterations)
        record(name, *run_warp(m, state0, ctrl, ns, device, opt, ws), limit=limit)
    if with_mjx:
        record("mjx_jax", run_mjx_jax(task, tau))
    if with_mjx_warp:
        record("mjx_warp", run_mjx_warp(m, state0, ctrl, ns))
        record("mjx_warp_warm_start", run_mjx_warp(m, state0, ctrl, ns, False))
    if with_c_variants:
        for name, (sens, ncon, niter) in c_variants(m, state0, ctrl, ns).items():
            record(
                name,
                sens,
                ncon,
                niter,
                limit=50 if "iterations_50" in name else m.opt.iterations,
            )
    return out


def _dump(out: dict, path: str | None) -> None:
    """Writes ``out`` to ``path`` (if given), after every run: a run cut short
    keeps what it measured."""
    if path:
        with open(path, "w") as f:
            json.dump(out, f, indent=1)


def _parser() -> argparse.ArgumentParser:
    """The flags of ``main`` (module doc)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--taus", type=float, nargs="+", default=[37.0])
    p.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0")
    p.add_argument(
        "--variants",
        nargs="*",
        default=list(WARP_VARIANTS),
        choices=list(WARP_VARIANTS),
    )
    p.add_argument(
        "--c-variants",
        action="store_true",
        help="also MuJoCo C against itself (perturbed, other settings)",
    )
    p.add_argument("--mjx", action="store_true", help="also MJX-JAX")
    p.add_argument(
        "--mjx-warp",
        action="store_true",
        help="also MJX-Warp (MJX's API, with and without physics.warp_cold_start)",
    )
    p.add_argument(
        "--per-step",
        action="store_true",
        help="keep the per-control-step ball deviation in the JSON",
    )
    p.add_argument(
        "--noisy",
        type=int,
        default=0,
        metavar="N",
        help="instead of the demo: N noisy policies, those that touch the cup",
    )
    p.add_argument(
        "--step",
        type=int,
        default=None,
        help="instead: the per-iteration table at this physics step (first --taus) "
        "and one-step comparisons from C's state around it",
    )
    p.add_argument("--max-contact", type=int, default=8)
    from aicsm_jax import _flags  # the seed: TaskOptions' row, the one generator

    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=("seed",),
        given={"seed": (0, 0)},
    )
    p.add_argument("--out", default=None)
    return p


def main():
    a = _parser().parse_args()
    if a.step is not None:
        tau = a.taus[0]
        out = {
            "device": a.device,
            "mujoco": mujoco.__version__,
            "tau": tau,
            "iterations": iteration_table(tau, a.step, a.device),
            "scan": step_scan(tau, a.step - 18, a.step + 24, a.device),
        }
        _dump(out, a.out)
        return
    if a.noisy:
        out = {"device": a.device, "mujoco": mujoco.__version__, "noisy": []}
        for i, (tau, ctrl) in enumerate(noisy_policies(a.noisy, a.seed, a.max_contact)):
            print(f"noisy policy {i} at {tau:g} cm", flush=True)
            out["noisy"].append(
                {
                    "tau": tau,
                    **one_tau(tau, a.device, a.variants, False, False, False, ctrl),
                }
            )
            _dump(out, a.out)
        return
    out = {"device": a.device, "mujoco": mujoco.__version__, "taus": {}}
    for tau in a.taus:
        t0 = time.time()
        out["taus"][f"{tau:g}"] = one_tau(
            tau,
            a.device,
            a.variants,
            a.c_variants,
            a.mjx,
            a.per_step,
            with_mjx_warp=a.mjx_warp,
        )
        print(f"{tau:g} cm: {time.time() - t0:.0f} s", flush=True)
        _dump(out, a.out)


if __name__ == "__main__":
    main()
