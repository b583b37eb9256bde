"""Milliseconds per batched physics step: MJX-JAX, MJX-Warp and MuJoCo C.

    python scripts/latency.py --out lat --batches 64,256,1024,4096,16384,32768
    python scripts/latency.py --out lat --configs c,jax_default --batches 64 --quick

Each configuration (``CONFIGS``: a physics setting plus the XLA flags it needs,
which JAX reads once per process) runs in its own subprocess, so one that fails
or hangs costs only its own time limit. Every configuration times the physics
stage alone on the same prepared controls: the demo policy plus exploration
noise at random task parameters, planned once, then
``tasks.inspect.physics_mjx`` (jitted) or ``tasks.inspect.physics_c``
(``mujoco.rollout`` on one thread per core). A row gives the first call
(compile included), the median of ``--repeat`` timed calls, ms per batched step
(the median over the rollout's physics steps) and ns per world-step. Each
configuration writes ``<out>/lat_<name>.json`` after every row, so a run cut
short keeps what it measured; ``<out>/latency.json`` merges them. A benchmark,
not a test: nothing here asserts a speed.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

TRITON = "--xla_gpu_triton_gemm_any=true"
# XLA command buffers (CUDA graphs) around loops and conditionals as well as
# the default kernels: the whole substep scan can then replay as one graph.
CMDBUF = (
    "--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,"
    "WHILE,CONDITIONAL --xla_gpu_graph_min_graph_size=1"
)
FAST = {"iterations": 4, "ls_iterations": 4, "jacobian": "dense"}
# name -> (physics overrides or preset, XLA_FLAGS); "c" is MuJoCo C.
CONFIGS = {
    "c": (None, ""),
    "jax_default": ({}, ""),
    "jax_fast": ("fast", TRITON),
    "jax_fast_notriton": ("fast", ""),
    "jax_default_triton": ({}, TRITON),
    "jax_fast_cmdbuf": ("fast", f"{TRITON} {CMDBUF}"),
    "jax_fast_unroll5": ({**FAST, "scan_unroll": 5}, TRITON),
    "warp": ({"impl": "warp"}, ""),
    "warp_graph_warp": ({"impl": "warp", "graph_mode": "warp"}, ""),
    "warp_graph_staged": ({"impl": "warp", "graph_mode": "warp_staged"}, ""),
    "warp_graph_jax": ({"impl": "warp", "graph_mode": "jax"}, ""),
    "warp_fast": ({**FAST, "impl": "warp"}, ""),
    "warp_nconmax4": ({"impl": "warp", "nconmax": 4, "njmax": 16}, ""),
}


def _rows_path(out: Path, name: str) -> Path:
    return out / f"lat_{name}.json"


def _physics_call(task, phys, ctrl, taus):
    """The timed call on prepared inputs: ``phys`` (the jitted MJX stage) on
    device arrays, or with ``phys`` None the MuJoCo C stage on numpy ones."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from aicsm_jax.tasks import inspect

    if phys is None:
        ctrl_np, taus_np = np.asarray(ctrl, float), np.asarray(taus)
        return lambda: inspect.physics_c(task, ctrl_np, taus_np)
    ctrl_j, taus_j = jax.block_until_ready((ctrl, jnp.asarray(taus)))
    return lambda: jax.block_until_ready(phys(ctrl_j, taus_j))


def _timed(call, repeat: int) -> tuple:
    """(the first call's s, compile included; ``repeat`` timed calls' s; the
    last call's output)."""
    t0 = time.perf_counter()
    out = call()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - t0)
    return first, times, out


def worker(a) -> None:
    """Times one configuration at every batch size (this process's XLA flags)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from aicsm_jax.io import write_json
    from aicsm_jax.study import device_info, versions
    from aicsm_jax.tasks import inspect, make_task
    from aicsm_jax.tasks.c_rollout import cpu_cores

    physics, xla = CONFIGS[a.worker]
    kw = {"horizon": a.horizon, "batch_mode": "vmap"}
    if physics:
        kw["physics"] = physics
    task = make_task(a.task, **kw)
    n_steps = int(task.n_control * task.n_substeps)
    rec = {
        "config": a.worker,
        "task": a.task,
        "physics": task.physics,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "horizon_s": a.horizon,
        "physics_steps_per_rollout": n_steps,
        "device": device_info(),
        "versions": versions(),
        "c_threads": cpu_cores(),
        "command": " ".join([sys.executable, *sys.argv]),
        "rows": [],
    }
    path = _rows_path(Path(a.out), a.worker)
    write_json(path, rec)
    rng = np.random.default_rng(0)
    plan = jax.jit(jax.vmap(task.plan))
    phys = None
    if a.worker != "c":
        phys = jax.jit(lambda u, t: inspect.physics_mjx(task, u, t))
    deadline = time.monotonic() + a.budget_s
    for B in a.batches:
        if time.monotonic() > deadline:
            rec["rows"].append({"worlds": B, "skipped": "time budget"})
            break
        taus = rng.choice(task.tau_values, size=B).astype(np.float32)
        thetas = (
            task.demo_theta()[None]
            + rng.normal(size=(B, task.n_params)).astype(np.float32)
            * task.exploration_std()[None]
        )
        ctrl = plan(jnp.asarray(thetas)).ctrl
        first, times, out = _timed(_physics_call(task, phys, ctrl, taus), a.repeat)
        med = float(np.median(times))
        qpos = np.asarray(out.qpos)
        row = {
            "worlds": B,
            "first_call_s": first,
            "median_s": med,
            "times_s": times,
            "ms_per_batched_step": 1e3 * med / n_steps,
            "ns_per_world_step": 1e9 * med / (n_steps * B),
            "steps_per_s": n_steps * B / med,
            "finite_worlds": int(np.isfinite(qpos).all(axis=(1, 2)).sum()),
        }
        rec["rows"].append(row)
        write_json(path, rec)
        print(
            f"{a.worker:>20s} {B:>6d} worlds: "
            f"{row['ms_per_batched_step']:8.4f} ms/step "
            f"{row['steps_per_s'] / 1e6:7.2f} M steps/s (first {first:.1f} s)",
            flush=True,
        )
    write_json(path, rec)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for the JSON files")
    p.add_argument("--task", default="ball_in_cup")
    p.add_argument("--configs", default="c,jax_default,jax_fast,warp")
    p.add_argument("--batches", default="64,256,1024,4096,16384,32768")
    from aicsm_jax import _flags  # the task's horizon: the one generator's row

    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=("horizon",),
        given={"horizon": (0.5, 0.5)},
    )
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument(
        "--budget-s", type=float, default=240, help="time limit per configuration"
    )
    p.add_argument("--quick", action="store_true", help="CPU-sized: 1 repeat")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    try:
        a.batches = [int(b) for b in str(a.batches).split(",") if b]
    except ValueError:
        p.error(f"--batches must be integers separated by commas, got {a.batches!r}")
    if not a.batches or min(a.batches) < 1:
        p.error(f"--batches must be integers >= 1, got {a.batches}")
    if not (a.horizon > 0 and a.repeat >= 1 and a.budget_s > 0):
        p.error("--horizon and --budget-s must be > 0, --repeat >= 1")
    if a.quick:
        a.repeat = 1
    if a.worker:
        return worker(a)
    names = [c for c in a.configs.split(",") if c]
    unknown = sorted(set(names) - set(CONFIGS))
    if unknown:
        p.error(f"unknown configs {unknown}; known: {sorted(CONFIGS)}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from aicsm_jax.io import write_json

    merged = {"configs": {}}
    for name in names:
        env = dict(os.environ)
        flags = CONFIGS[name][1]
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {flags}".strip()
        cmd = [
            sys.executable,
            __file__,
            "--worker",
            name,
            "--out",
            str(out),
            "--task",
            a.task,
            "--batches",
            ",".join(map(str, a.batches)),
            "--horizon",
            str(a.horizon),
            "--repeat",
            str(a.repeat),
            "--budget-s",
            str(a.budget_s),
        ]
        t0 = time.monotonic()
        try:
            r = subprocess.run(cmd, env=env, timeout=a.budget_s + 120)
            status = "ok" if r.returncode == 0 else f"exit {r.returncode}"
        except subprocess.TimeoutExpired:
            status = "time limit"
        path = _rows_path(out, name)
        rec = json.loads(path.read_text()) if path.is_file() else {"rows": []}
        rec["status"] = status
        rec["wall_s"] = time.monotonic() - t0
        merged["configs"][name] = rec
        write_json(out / "latency.json", merged)
        print(f"== {name}: {status} ({rec['wall_s']:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
