"""The ``aicsm-jax`` console script: run, plot, rollout, render, experiment."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _task_kwargs(args) -> dict:
    kw = {}
    if getattr(args, "horizon", None) is not None:
        kw["horizon"] = args.horizon
    if getattr(args, "backend", "mjx") != "mjx":
        kw["backend"] = args.backend
    return kw


def _load_policy(task, spec: str) -> np.ndarray:
    if spec == "demo":
        return np.asarray(task.demo_theta(), np.float32)
    path = Path(spec)
    if not path.is_file():
        raise SystemExit(f"error: --policy must be 'demo' or a .npy file, got {spec!r}")
    theta = np.load(path)
    if theta.shape != (task.n_params,):
        raise SystemExit(
            f"error: policy in {path} has shape {theta.shape}, expected ({task.n_params},)"
        )
    return theta.astype(np.float32)


def cmd_run(args) -> int:
    from aicsm_jax.learners import LearnerConfig
    from aicsm_jax.study import ResultsError, StudySpec, run_study

    cfg = LearnerConfig(
        learner=args.learner,
        n_updates=args.updates,
        n_init_updates=args.init_updates,
        delta=args.delta,
        n_rollouts=args.rollouts,
        n_best=min(args.rollouts, 10),
        csm_kernel=args.kernel,
        csm_selection=args.selection,
        eisp_variant=args.eisp_variant,
        c_d=args.c_d,
    )
    try:
        cfg.validate()
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    spec = StudySpec(
        task=args.task,
        learner=cfg,
        n_seeds=args.seeds,
        seed=args.seed,
        chunk=args.chunk,
        task_kwargs=_task_kwargs(args),
        batch_mode=args.batch_mode or ("vmap" if args.backend == "c" else "auto"),
    )
    try:
        hist = run_study(spec, args.out, resume=args.resume)
    except (ResultsError, FileExistsError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    from aicsm_jax.learners import updates_to_success

    first = updates_to_success(hist["success_rate"])
    ok = np.isfinite(first)
    msg = {
        "out": str(args.out),
        "final_sp_exp_mean": float(hist["sp_exp"][:, -1].mean()),
        "final_success_rate_mean": float(hist["success_rate"][:, -1].mean()),
        "seeds_all_success": int(ok.sum()),
        "median_updates_to_all_success": float(np.median(first[ok]))
        if ok.any()
        else None,
    }
    print(json.dumps(msg, indent=2))
    return 0


def cmd_plot(args) -> int:
    from aicsm_jax.plots import plot_studies
    from aicsm_jax.study import ResultsError, load_results

    try:
        results = [load_results(d, allow_incomplete=args.partial) for d in args.dirs]
    except ResultsError as e:
        raise SystemExit(f"error: {e}") from None
    out = args.out or args.dirs[0]
    for p in plot_studies(results, out, metric=args.metric):
        print(p)
    return 0


def cmd_rollout(args) -> int:
    from aicsm_jax.tasks import make_task

    task = make_task(args.task, **_task_kwargs(args))
    theta = _load_policy(task, args.policy)
    try:
        res = task.rollout(theta[None], np.array([args.tau], np.float32))
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    out = {k: np.asarray(v)[0].item() for k, v in res._asdict().items()}
    out.update(task=args.task, tau=args.tau, policy=args.policy)
    print(json.dumps(out, indent=2))
    return 0


def cmd_render(args) -> int:
    from aicsm_jax import render
    from aicsm_jax.tasks import make_task

    task = make_task(args.task, **_task_kwargs(args))
    theta = _load_policy(task, args.policy)
    try:
        from aicsm_jax.tasks.base import check_inputs

        check_inputs(task, theta[None], np.array([args.tau], np.float32))
        paths = render.render_task(
            task, theta, args.tau, args.out, n_frames=args.frames
        )
    except (ValueError, RuntimeError) as e:
        raise SystemExit(f"error: {e}") from None
    for p in paths:
        print(p)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="aicsm-jax",
        description="Active incremental learning of a contextual skill model (JAX + MJX).",
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    tasks = ["ball_in_cup", "basketball", "toy"]

    r = sub.add_parser("run", help="run a study (many seeds of one learner)")
    r.add_argument("--task", choices=tasks, default="ball_in_cup")
    r.add_argument(
        "--learner", choices=["active", "random", "dasilva"], default="active"
    )
    r.add_argument("--seeds", type=int, default=2)
    r.add_argument("--seed", type=int, default=0, help="base seed")
    r.add_argument("--updates", type=int, default=40, help="policy-update budget")
    r.add_argument("--init-updates", type=int, default=6, help="PoWER updates on tau0")
    r.add_argument("--delta", type=int, default=2)
    r.add_argument("--rollouts", type=int, default=10, help="PoWER rollouts per update")
    r.add_argument("--kernel", choices=["gpdmp", "rbf"], default="gpdmp")
    r.add_argument("--selection", choices=["regions", "all"], default=None)
    r.add_argument(
        "--eisp-variant", choices=["as_written", "candidate"], default="as_written"
    )
    r.add_argument("--c-d", type=float, default=-0.1)
    r.add_argument("--horizon", type=float, default=None, help="episode length (s)")
    r.add_argument("--chunk", type=int, default=5, help="updates per checkpoint")
    r.add_argument(
        "--batch-mode",
        choices=["auto", "vmap", "map"],
        default=None,
        help="seeds per device: vmap (GPU, and with --backend c), map (CPU)",
    )
    r.add_argument(
        "--backend",
        choices=["mjx", "c"],
        default="mjx",
        help="physics: MJX (fast on a GPU) or MuJoCo C (fast on a CPU)",
    )
    r.add_argument("--out", required=True)
    r.add_argument("--resume", action="store_true")
    r.set_defaults(fn=cmd_run)

    pl = sub.add_parser("plot", help="plot one or more finished studies")
    pl.add_argument("dirs", nargs="+")
    pl.add_argument("--out", default=None, help="folder for PNGs (default: first dir)")
    pl.add_argument("--metric", choices=["sp_exp", "sp_lin"], default="sp_exp")
    pl.add_argument("--partial", action="store_true", help="plot unfinished studies")
    pl.set_defaults(fn=cmd_plot)

    ro = sub.add_parser("rollout", help="evaluate one policy on one task parameter")
    ro.add_argument("--task", choices=tasks, required=True)
    ro.add_argument("--tau", type=float, required=True)
    ro.add_argument("--policy", default="demo", help="'demo' or a .npy file")
    ro.add_argument("--horizon", type=float, default=None)
    ro.add_argument("--backend", choices=["mjx", "c"], default="mjx")
    ro.set_defaults(fn=cmd_rollout)

    re = sub.add_parser("render", help="write a GIF and a PNG filmstrip of a rollout")
    re.add_argument("--task", choices=["ball_in_cup", "basketball"], required=True)
    re.add_argument("--tau", type=float, required=True)
    re.add_argument("--policy", default="demo")
    re.add_argument("--horizon", type=float, default=None)
    re.add_argument("--frames", type=int, default=8, help="frames in the filmstrip")
    re.add_argument("--out", required=True, help="output file (.gif); .png beside it")
    re.set_defaults(fn=cmd_render)

    from aicsm_jax.experiments import cli as experiments_cli

    experiments_cli.add_parser(sub)  # aicsm-jax experiment NAME ...
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
