"""``aicsm-jax rollout``, ``export-scene`` and ``render``: one policy on one
task parameter, evaluated, written as a compiled scene, or filmed."""

from __future__ import annotations

import json
from pathlib import Path

from aicsm_jax.console import options
from aicsm_jax.console.errors import check_out, fail, number_flags, os_error

# What render.render_task uses of a task (optional capabilities, not protocol).
RENDER_NEEDS = ("qpos_trajectory", "c_model|mj_model", "rollout_c")


def cmd_rollout(args) -> int:
    """``aicsm-jax rollout``: one policy at one task parameter; JSON on stdout."""
    import numpy as np

    from aicsm_jax.machine import check_rollout
    from aicsm_jax.tasks import base, protocol

    options.check_task_flags(args)
    options.pick_backend(args)
    task = options.make_task(args.task, options.task_kwargs(args))
    theta = options.load_policy(task, args.policy)
    try:
        check_rollout(task)
        res = base.rollout(task, theta[None], np.array([args.tau], np.float32))
    except (ValueError, MemoryError) as e:
        fail(str(e))
    out = {k: np.asarray(getattr(res, k))[0].item() for k in protocol.RESULT_FIELDS}
    out.update(task=args.task, tau=args.tau, policy=args.policy)
    from aicsm_jax.io import dumps

    print(dumps(out, indent=2))
    return 0


def cmd_export_scene(args) -> int:
    """Writes the compiled MjModel of a task at one task parameter (``.mjb``)."""
    import numpy as np

    if args.task not in ("ball_in_cup", "basketball", "basketball2d"):
        fail(f"--task must be a MuJoCo task, got {args.task!r}")
    out = Path(args.out)
    if out.suffix != ".mjb":
        fail(f"--out must name a .mjb file, got {args.out!r}")
    if out.is_symlink() or out.is_dir():
        fail(f"--out {args.out!r} is a link or a folder; name a new file")
    task = options.make_task(args.task, options.task_kwargs(args))
    grid = np.asarray(task.tau_values)
    dims = 1 if grid.ndim == 1 else grid.shape[1]
    if len(args.tau) != dims:
        fail(
            f"--tau takes {dims} number{'s' if dims > 1 else ''} for {args.task} "
            f"(its task parameter has {dims} dimension{'s' if dims > 1 else ''}), "
            f"got {len(args.tau)}: {args.tau}"
        )
    tau = np.asarray(args.tau if len(args.tau) > 1 else args.tau[0], np.float32)
    try:
        from aicsm_jax.tasks.base import check_inputs

        check_inputs(task, task.demo_theta(), tau)
    except ValueError as e:
        fail(str(e))
    import mujoco

    from aicsm_jax.io import atomic_write

    m = task.c_model(args.tau[0] if len(args.tau) == 1 else tuple(args.tau))
    buf = np.empty(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    try:
        atomic_write(out, lambda f: f.write(buf.tobytes()), "wb")
    except OSError as e:
        fail(f"cannot write --out {args.out}: {os_error(e)}")
    print(
        json.dumps(
            {
                "out": str(out),
                "task": args.task,
                "tau": args.tau,
                "physics": task.physics,
                "timestep": m.opt.timestep,
                "bytes": int(buf.size),
            }
        )
    )
    return 0


def cmd_render(args) -> int:
    """``aicsm-jax render``: a GIF and a PNG filmstrip of one rollout."""
    import numpy as np

    if args.frames < 1:
        fail(f"--frames must be >= 1, got {args.frames}")
    check_out(args.out)
    options.check_task_flags(args, ("horizon",))
    number_flags(args, {"tau": ("--tau", None, False)})
    if (args.study is None) == (args.task is None):
        fail("give --task (with --policy) or --study (with --seed)")
    if args.allow_code and args.study is None:
        fail("--allow-code goes with --study (a --task is named by you already)")
    if args.study is not None:
        task, theta = _study_policy(args)
    else:
        task = options.make_task(args.task, options.task_kwargs(args))
        theta = options.load_policy(task, args.policy)
    from aicsm_jax import render
    from aicsm_jax.tasks import protocol
    from aicsm_jax.tasks.base import check_inputs

    try:
        protocol.require(task, RENDER_NEEDS, "rendering")
        check_inputs(task, theta[None], np.array([args.tau], np.float32))
        paths = render.render_task(
            task, theta, args.tau, args.out, n_frames=args.frames, progress=True
        )
    except (ValueError, RuntimeError, protocol.TaskError, MemoryError) as e:
        fail(str(e))
    except OSError as e:
        fail(f"cannot write --out {args.out}: {os_error(e)}")
    for p in paths:
        print(p)
    return 0


def _study_policy(args):
    """(task, theta) of the learned CSM of ``--study`` at ``--tau``."""
    from aicsm_jax import export
    from aicsm_jax.study import ResultsError, StudySpec, load_results

    if args.policy != "demo":
        fail("--policy does not go with --study (the study's CSM gives the policy)")
    try:
        res = load_results(args.study, allow_incomplete=True)
    except ResultsError as e:
        fail(str(e))
    spec = StudySpec.from_json(res["meta"]["spec"])
    if spec.task == "toy":
        fail("the study's task is 'toy', which has no scene to render")
    if isinstance(spec.task, dict):
        fail(
            f"the study ran a task object ({spec.task_name!r}), which the command "
            "line cannot rebuild; render it from Python (aicsm_jax.render)"
        )
    kw = {k: v for k, v in spec.task_kwargs.items() if k != "backend"}
    if args.horizon is not None:
        kw["horizon"] = args.horizon
    from aicsm_jax.tasks import load_recorded_task

    try:
        task = load_recorded_task(
            spec.task,
            kw,
            allow_code=args.allow_code,
            where=f"{args.study}/config.json",
        )
    except (ValueError, TypeError) as e:
        fail(str(e))
    try:
        theta = export.csm_policy(res, args.seed, args.tau, task=task)
    except ValueError as e:
        fail(str(e))
    return task, theta
