"""Benchmarks: simulation throughput, full studies, the model side, a profile.

    python scripts/bench.py --quick            # CPU, tiny sizes, < 2 minutes
    python scripts/bench.py --out bench.json   # the full run (GPU)

Every figure is a ratio against a baseline measured in the same run: MJX
against MuJoCo C (``mujoco.rollout``, one thread per core) on the same scene,
horizon and physics settings; our jitted GP + EISP against scikit-learn plus a
numpy loop. Results go to a JSON file (``--out``) and a table on stdout.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import os
import sys
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import batching, benchmark
from aicsm_jax.io import write_json
from aicsm_jax.learners import Learner, LearnerConfig
from aicsm_jax.study import (
    StudySpec,
    device_info,
    peak_device_bytes,
    run_study,
    seed_keys,
    versions,
)
from aicsm_jax.tasks import inspect, make_task
from aicsm_jax.tasks.c_rollout import cpu_cores
from aicsm_jax.tasks.scene import PHYSICS_PRESETS, check_physics


# -- 1. simulation throughput ---------------------------------------------------
def _physics(spec: str) -> dict:
    """A preset name or a JSON object of ``scene.PHYSICS_KEYS`` overrides."""
    return check_physics(spec if spec in PHYSICS_PRESETS else json.loads(spec))


def _task_kwargs(horizon: float | None, physics: dict) -> dict:
    kw = {} if horizon is None else {"horizon": horizon}
    return {**kw, "physics": physics} if physics else kw


def bench_sim(
    task_name: str,
    batches,
    horizon: float | None,
    repeat: int,
    physics: dict | None = None,
    c_path: bool = True,
    on_row=None,
) -> dict:
    task = make_task(task_name, **_task_kwargs(horizon, physics or {}))
    n_steps = int(task.n_control * task.n_substeps)  # physics steps per rollout
    rng = np.random.default_rng(0)
    out = {
        "task": task_name,
        "physics": physics or {},
        "physics_steps_per_rollout": n_steps,
        "rows": [],
    }
    threads = cpu_cores()
    for B in batches:
        taus = rng.choice(task.tau_values, size=B).astype(np.float32)
        thetas = (
            task.demo_theta()[None]
            + rng.normal(size=(B, task.n_params)).astype(np.float32)
            * task.exploration_std()[None]
        )
        ev = jax.jit(task.evaluate)
        first, med, res = benchmark.timed(
            ev, jnp.asarray(thetas), jnp.asarray(taus), repeat=repeat
        )
        mjx_sps = B * n_steps / med
        # MuJoCo C on the same scene, controls and horizon, one thread per core,
        # after a warm-up call that builds the per-tau models, initial states and
        # the thread pool. Two figures: ``mujoco.rollout`` alone on prepared
        # controls (the physics, the strict baseline the ratio uses), and the
        # task's whole C path (plans in JAX, rollout, copies) as the C backend
        # runs it.
        # Warm-up on every tau of the grid (so the timed runs build nothing).
        grid = np.asarray(task.tau_values, np.float32)
        inspect.simulate_c(
            task,
            np.broadcast_to(thetas[:1], (grid.size, task.n_params)),
            grid,
            n_threads=threads,
        )
        ctrl, _, _ = inspect.controls(task, thetas)
        t0 = time.perf_counter()
        inspect.c_rollout(task).run(ctrl, taus, threads)
        c_time = time.perf_counter() - t0
        c_path_time = float("nan")
        if c_path:
            t0 = time.perf_counter()
            inspect.simulate_c(task, thetas, taus, n_threads=threads)
            c_path_time = time.perf_counter() - t0
        c_sps = B * n_steps / c_time
        row = {
            "batch": B,
            "mjx_compile_s": first - med,
            "mjx_s": med,
            "mjx_steps_per_s": mjx_sps,
            "c_threads": threads,
            "c_s": c_time,
            "c_steps_per_s": c_sps,
            "c_path_s": c_path_time,
            "c_path_steps_per_s": B * n_steps / c_path_time,
            "ratio_mjx_over_c": mjx_sps / c_sps,
            "finite": bool(np.all(np.isfinite(np.asarray(res.reward_lin)))),
        }
        out["rows"].append(row)
        if on_row is not None:
            on_row(out)
        print(
            f"  sim {task_name} B={B:6d}: MJX {mjx_sps / 1e6:7.3f} M steps/s, "
            f"C({threads} thr) {c_sps / 1e6:6.3f} M steps/s, "
            f"ratio {mjx_sps / c_sps:6.2f}",
            flush=True,
        )
    return out


# -- 2. full study ----------------------------------------------------------------
def bench_study(
    task_name,
    seeds_list,
    updates,
    horizon,
    learners=("active", "random"),
    out_root=None,
    physics: dict | None = None,
    chunk: int | None = None,
    on_row=None,
):
    """Times whole studies (compilation included), one per learner and size.

    With ``chunk`` < ``updates`` the later chunks reuse the first chunk's
    program, so ``first_chunk_s - later_chunk_s`` estimates the compile time.
    """
    rows = []
    kw = _task_kwargs(horizon, physics or {})
    for n in seeds_list:
        for lrn in learners:
            cfg = LearnerConfig(learner=lrn, n_updates=updates)
            spec = StudySpec(
                task=task_name,
                learner=cfg,
                n_seeds=n,
                chunk=chunk or updates,
                task_kwargs=kw,
            )
            chunk_s = []
            t_last = [0.0]

            def tick(line, t_last=t_last, chunk_s=chunk_s):
                print("   ", line, flush=True)
                now = time.perf_counter()
                chunk_s.append(now - t_last[0])
                t_last[0] = now

            t0 = t_last[0] = time.perf_counter()
            out = None if out_root is None else f"{out_root}/{task_name}_{lrn}_{n}"
            hist = run_study(spec, out, progress=tick)
            wall = time.perf_counter() - t0
            rows.append(
                {
                    "task": task_name,
                    "learner": lrn,
                    "seeds": n,
                    "updates": updates,
                    "wall_s_incl_compile": wall,
                    "s_per_seed": wall / n,
                    "final_sp_exp": float(hist["sp_exp"][:, -1].mean()),
                    "final_success": float(hist["success_rate"][:, -1].mean()),
                    "peak_bytes": peak_device_bytes(),
                    "chunk": spec.chunk,
                    "chunk_s": chunk_s,
                    "physics": physics or {},
                }
            )
            full = chunk_s[1:-1] if updates % spec.chunk else chunk_s[1:]
            if full:  # later full chunks run the first chunk's compiled program
                later = float(np.median(full))
                rows[-1]["later_chunk_s"] = later
                rows[-1]["compile_s_est"] = chunk_s[0] - later
            if on_row is not None:
                on_row(rows)
            print(
                f"  study {task_name}/{lrn} seeds={n:5d}: {wall:8.1f} s "
                f"({wall / n * 1e3:8.1f} ms/seed), "
                f"final SP {rows[-1]['final_sp_exp']:.3f}",
                flush=True,
            )
    return rows


def bench_study_joint(
    task_name,
    seeds_list,
    updates,
    horizon,
    physics=None,
    chunk=None,
    on_row=None,
    backend="mjx",
):
    """Active and random as one program over (learner, seed) pairs.

    Each run equals its learner's run alone (tests/test_learners.py); the two
    learners share every sequential physics call instead of making their own.
    ``backend="c"`` runs the same study on MuJoCo C (all host cores), the
    baseline a user would otherwise pick.
    """
    rows = []
    task = make_task(task_name, backend=backend, **_task_kwargs(horizon, physics or {}))
    act = LearnerConfig(learner="active", n_updates=updates)
    lrn = Learner(task, act, joint=(act.replace(learner="random"),))
    c = chunk or updates
    for n in seeds_list:
        t0 = time.perf_counter()
        keys = seed_keys(0, n)
        idx = jnp.repeat(jnp.arange(2, dtype=jnp.int32), n)
        init = jax.jit(lambda k, i: batching.batch_map(lambda a: lrn.init(*a), (k, i)))
        state = init(jnp.concatenate([keys, keys]), idx)
        progs, hists, chunk_s, done = {}, [], [], 0
        while done < updates:
            m = min(c, updates - done)
            if m not in progs:
                progs[m] = jax.jit(
                    lambda st, u0, m=m: batching.batch_map(
                        lambda x: lrn.advance(x, m, u0), st
                    )
                )
            tc = time.perf_counter()
            state, h = progs[m](state, jnp.int32(done))
            h = jax.tree.map(np.asarray, h)  # waits for the chunk
            chunk_s.append(time.perf_counter() - tc)
            hists.append(h)
            done += m
            print(
                f"    joint seeds={n}: {done}/{updates} ({chunk_s[-1]:.1f} s)",
                flush=True,
            )
        wall = time.perf_counter() - t0
        sp = np.concatenate([h.sp_exp for h in hists], axis=1)
        sr = np.concatenate([h.success_rate for h in hists], axis=1)
        row = {
            "task": task_name,
            "learner": "active+random",
            "joint": True,
            "seeds": n,
            "runs": 2 * n,
            "updates": updates,
            "wall_s_incl_compile": wall,
            "s_per_seed": wall / (2 * n),
            "chunk": c,
            "chunk_s": chunk_s,
            "physics": physics or {},
            "backend": backend,
            "peak_bytes": peak_device_bytes(),
        }
        for i, name in enumerate(("active", "random")):
            row[f"final_sp_exp_{name}"] = float(sp[i * n : (i + 1) * n, -1].mean())
            row[f"final_success_{name}"] = float(sr[i * n : (i + 1) * n, -1].mean())
        full = chunk_s[1:-1] if updates % c else chunk_s[1:]
        if full:
            row["later_chunk_s"] = float(np.median(full))
            row["compile_s_est"] = chunk_s[0] - row["later_chunk_s"]
        rows.append(row)
        print(
            f"  joint study {task_name} active+random seeds={n:5d} each: {wall:8.1f} s",
            flush=True,
        )
        if on_row is not None:
            on_row(rows)
    return rows


# -- 3. model side ----------------------------------------------------------------
def bench_model(n_seeds: int, gp_steps: int, restarts: int) -> dict:
    res = benchmark.model_side(n_seeds, gp_steps, restarts)
    med, sk_time = res["jax_s"], res["sklearn_numpy_s"]
    print(
        f"  model: {n_seeds} seeds GP fit + EISP: jax {med * 1e3:.1f} ms "
        f"(compile {res['jax_compile_s']:.1f} s), sklearn+numpy {sk_time:.2f} s, "
        f"speed-up {sk_time / med:.0f}x, same argmax "
        f"{res['argmax_agreement'] * 100:.0f}%",
        flush=True,
    )
    return res


# -- 4. where the time goes ------------------------------------------------------
def bench_profile(
    task_name: str,
    n_seeds: int,
    horizon: float | None,
    backend: str = "mjx",
    physics: dict | None = None,
) -> dict:
    """Times a block of active-learner updates and its pieces (see
    ``aicsm_jax.benchmark.profile_update``)."""
    task = make_task(task_name, backend=backend, **_task_kwargs(horizon, physics or {}))
    r = benchmark.profile_update(task, n_seeds, backend)
    print(
        f"  profile {task_name} ({backend}, {n_seeds} seeds), per update: whole "
        f"{r['whole_update_s']:.3f} s, rollouts {r['rollouts_s']:.3f} s, GP+EISP "
        f"{r['reward_gp_and_eisp_s']:.3f} s, CSM {r['csm_fit_predict_s']:.3f} s, "
        f"GP+EISP share {100 * r['gp_eisp_share']:.1f}%, model share "
        f"{100 * r['model_share']:.1f}%",
        flush=True,
    )
    return r


def _parser() -> argparse.ArgumentParser:
    """The flags of ``main`` (module doc)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="tiny CPU run (< 2 min)")
    p.add_argument("--out", default=None, help="JSON file for the raw results")
    p.add_argument("--parts", default="sim,study,model,profile")
    p.add_argument("--tasks", default="ball_in_cup,basketball")
    p.add_argument("--batches", default="1024,4096,16384,32768")
    p.add_argument("--study-seeds", default="32,256,1024")
    from aicsm_jax import _flags  # the studies' sizes: the one generator's rows

    _flags.add_dataclass_flags(
        p,
        "PoWER runs",
        _flags.table()["experiments"]["csm-optima"]["options"],
        only=("updates",),
        given={"updates": (40, 40)},
    )
    _flags.add_dataclass_flags(
        p,
        "TaskOptions",
        _flags.table()["task_options"],
        only=("horizon",),
        given={"horizon": (None, "the task's")},
    )
    p.add_argument("--repeat", type=int, default=3, help="timed repeats (sim)")
    p.add_argument("--study-out", default=None, help="keep the studies' results here")
    p.add_argument("--study-learners", default="active,random")
    p.add_argument(
        "--study-chunk",
        type=int,
        default=None,
        help="updates per chunk of the studies (default: all in one); with "
        "several chunks the compile time is estimated",
    )
    p.add_argument(
        "--study-joint",
        action="store_true",
        help="run active and random as one program (over learner x seed pairs)",
    )
    p.add_argument(
        "--physics",
        default="default",
        help=f"solver settings of the scenes: {sorted(PHYSICS_PRESETS)} or a JSON "
        "object of overrides (MJX and MuJoCo C alike)",
    )
    p.add_argument(
        "--no-c-path",
        action="store_true",
        help="sim: time only the strict MuJoCo C baseline, not the task's C path",
    )
    p.add_argument(
        "--compile-cache",
        default=None,
        help="folder of a persistent XLA compilation cache (default: none)",
    )
    p.add_argument(
        "--study-backend",
        choices=["mjx", "c"],
        default="mjx",
        help="physics of the joint study (--study-joint): MJX, or MuJoCo C on "
        "every host core",
    )
    p.add_argument(
        "--profile-backend",
        default="mjx",
        choices=("mjx", "c"),
        help="rollouts of the profile in MJX or MuJoCo C (the fast CPU path)",
    )
    p.add_argument(
        "--profile-seeds",
        type=int,
        default=256,
        help="seeds of the profile (with --quick: 2 seeds of the toy task, and "
        "--profile-backend is not used)",
    )
    return p


class _Sizes(NamedTuple):
    """How big a run is."""

    tasks: list
    batches: list
    seeds: list
    updates: int
    horizon: float | None
    model: tuple  # bench_model's seeds, gp_steps, restarts
    prof_seeds: int
    repeat: int
    toy: bool  # the profile and the studies run the toy task


def _sizes(a) -> _Sizes:
    """``--quick`` is CI-sized: the MJX scene at a tiny batch and horizon, the
    learner parts on the toy task (MJX learners compile for minutes on a CPU)."""
    tasks = a.tasks.split(",")
    if a.quick:
        return _Sizes(tasks[:1], [4], [2], 8, 0.2, (16, 30, 1), 2, 1, True)
    batches = [int(b) for b in a.batches.split(",")]
    seeds = [int(s) for s in a.study_seeds.split(",")]
    z = (a.updates, a.horizon, (256, 100, 2), a.profile_seeds, a.repeat, False)
    return _Sizes(tasks, batches, seeds, *z)


def _run_studies(a, z: _Sizes, physics: dict, on_rows) -> None:
    """One joint program (``--study-joint``, on ``--study-backend``) or one MJX
    study per learner; the toy task's defaults with ``--quick``."""
    head = ("toy" if z.toy else z.tasks[0], z.seeds, z.updates)
    head += (None if z.toy else z.horizon,)
    phys, backend = ({}, "mjx") if z.toy else (physics, a.study_backend)
    if a.study_joint:
        bench_study_joint(*head, phys, a.study_chunk, on_rows, backend)
        return
    learners = tuple(a.study_learners.split(","))
    bench_study(*head, learners, a.study_out, phys, a.study_chunk, on_rows)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    physics = _physics(args.physics)
    if args.compile_cache:
        jax.config.update("jax_compilation_cache_dir", args.compile_cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    parts = set(args.parts.split(","))
    z = _sizes(args)
    report = {
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "versions": versions(),
        "device": device_info(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "physics": physics,
    }
    t_all = time.perf_counter()

    def save(*_):
        # After every row, so that a run cut short keeps what it measured.
        report["total_s"] = time.perf_counter() - t_all
        if args.out:
            write_json(args.out, report)

    print(f"device: {report['device']}", flush=True)
    if "sim" in parts:
        report["sim"], c_path = [], not args.no_c_path
        for t in z.tasks:
            report["sim"].append({"task": t, "rows": []})

            def on_row(res):
                report["sim"][-1] = res
                save()

            bench_sim(t, z.batches, z.horizon, z.repeat, physics, c_path, on_row)
    if "model" in parts:
        report["model"] = bench_model(*z.model)
        save()
    if "profile" in parts:
        report["profile"] = bench_profile(
            "toy" if z.toy else z.tasks[0],
            z.prof_seeds,
            None if z.toy else z.horizon,
            "mjx" if z.toy else args.profile_backend,
            {} if z.toy else physics,
        )
        save()
    if "study" in parts:
        report["study"] = []

        def on_rows(rows):
            report["study"] = rows
            save()

        _run_studies(args, z, physics, on_rows)
    save()
    print(f"total {report['total_s']:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
