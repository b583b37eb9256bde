"""Largest contact and constraint counts of a task's scene over noisy policies.

    python scripts/scene_capacity.py --tasks ball_in_cup basketball --policies 200

MuJoCo C steps the demo and ``--policies`` policies drawn with the task's
exploration noise (at 1x and 3x its std) at random task parameters, and records
the largest ``ncon`` and ``nefc`` of any world at any physics step. These size
MJX-Warp's buffers (``aicsm_jax.tasks.physics.WARP_CAPACITY``, docs/scenes.md).
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json

import mujoco
import numpy as np

from aicsm_jax.io import write_json
from aicsm_jax.tasks import inspect, make_task


def capacity(task_name: str, n_policies: int, seed: int = 0) -> dict:
    """Max ncon / nefc over the demo and noisy policies (MuJoCo C, mj_step)."""
    task = make_task(task_name, batch_mode="map")
    rng = np.random.default_rng(seed)
    taus = rng.choice(task.tau_values, size=n_policies + 1).astype(np.float32)
    scale = np.where(np.arange(n_policies + 1) % 2 == 0, 1.0, 3.0)[:, None]
    thetas = (
        task.demo_theta()[None]
        + scale
        * rng.normal(size=(n_policies + 1, task.n_params)).astype(np.float32)
        * task.exploration_std()[None]
    )
    thetas[0] = task.demo_theta()
    ctrl = inspect.controls(task, thetas)[0]
    max_con = max_efc = 0
    worlds_with_contact = 0
    for b, tau in enumerate(taus):
        m = task.c_model(float(tau))
        d = mujoco.MjData(m)
        mujoco.mj_setState(
            m,
            d,
            inspect.initial_state_c(task, float(tau)),
            mujoco.mjtState.mjSTATE_FULLPHYSICS,
        )
        touched = False
        for u in ctrl[b]:
            d.ctrl[:] = u
            for _ in range(task.n_substeps):
                mujoco.mj_step(m, d)
                max_con = max(max_con, int(d.ncon))
                max_efc = max(max_efc, int(d.nefc))
                touched |= d.ncon > 0
        worlds_with_contact += int(touched)
    return {
        "task": task_name,
        "policies": int(n_policies + 1),
        "max_ncon": max_con,
        "max_nefc": max_efc,
        "worlds_with_contact": worlds_with_contact,
        "mujoco": mujoco.__version__,
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["ball_in_cup", "basketball"])
    p.add_argument("--policies", type=int, default=200)
    p.add_argument("--out", default=None, help="JSON file for the rows")
    a = p.parse_args(argv)
    if a.policies < 0:
        p.error(f"--policies must be >= 0, got {a.policies}")
    rows = [capacity(t, a.policies) for t in a.tasks]
    for r in rows:
        print(json.dumps(r))
    if a.out:
        write_json(a.out, {"rows": rows})


if __name__ == "__main__":
    main()
