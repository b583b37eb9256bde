"""``aicsm-jax run``: one study (or a joint study of several learners) from
its flags, a JSON summary on stdout, progress on stderr."""

from __future__ import annotations

import json
import sys
import typing
from pathlib import Path

from aicsm_jax._cache import compile_cache
from aicsm_jax.console import options
from aicsm_jax.console.errors import check_out, fail, os_error
from aicsm_jax.console.signals import Signals


def cmd_run(args) -> int:
    """``aicsm-jax run``: runs (or resumes) a study; its JSON summary on stdout."""
    from aicsm_jax.study import DivergenceError, ResultsError, StudySpec, run_study
    from aicsm_jax.tasks import TaskError

    check_out(args.out)
    options.check_task_flags(args)
    options.pick_backend(args)
    try:
        cfg = options.learner_config(args)
        spec = StudySpec(
            task=args.task,
            learner=cfg,
            n_seeds=args.n_seeds,
            seed=args.seed,
            chunk=args.chunk,
            task_kwargs=options.task_kwargs(args),
            batch_mode=args.batch_mode or ("vmap" if args.backend == "c" else "auto"),
            learners=args.learner if len(args.learner) > 1 else (),
        )
        spec.check()
    except ValueError as e:  # named by the flag that set it, not the field
        fail(_run_flag_error(str(e)))
    log = _loggers(args, spec)
    if not args.no_compile_cache:
        compile_cache()
    try:
        hist = run_study(
            spec,
            args.out,
            resume=args.resume,
            force=args.force,
            progress=None if args.quiet else "bar",
            callback=log,
            allow_divergence=args.allow_divergence,
        )
    except (ResultsError, DivergenceError, ValueError, TaskError, MemoryError) as e:
        fail(str(e))
    except OSError as e:
        fail(f"cannot write the study into --out {args.out}: {os_error(e)}")
    except KeyboardInterrupt:
        if spec.learners:
            _interrupted(*(Path(args.out) / k for k in spec.parts()))
        _interrupted(args.out)
    finally:
        log.close()

    if spec.learners:  # a joint study: one summary per learner's folder
        msg = {
            k: _summary(hist[k], Path(args.out) / k, part)
            for k, part in spec.parts().items()
        }
    else:
        msg = _summary(hist, args.out, spec)
    print(json.dumps(msg, indent=2, allow_nan=False))
    return 0


def _divergence_summary(hist, spec, out) -> dict:
    """The run summary's diverged rollouts (``analysis.divergence_totals``), at
    the task parameters of the study's config."""
    from aicsm_jax.analysis import divergence_totals
    from aicsm_jax.study import load_config

    taus = load_config(out)["tau_values"]
    return divergence_totals(hist, spec.learner.n_rollouts, taus)


def _loggers(args, spec):
    """The ``--log`` loggers of a study (a missing extra: one line, exit 1)."""
    from aicsm_jax.loggers import LogFileError, Loggers, MissingExtraError

    try:
        names = [n for group in args.log for n in group]
        return Loggers.named(names, args.out, spec, resume=args.resume)
    except (MissingExtraError, LogFileError) as e:
        fail(str(e))


def _interrupted(*outs) -> typing.NoReturn:
    """Says what a stopped study kept, then exits with the signal's status."""
    from aicsm_jax.study import ResultsError, load_config

    signals = Signals.active()
    how = "stopped by SIGTERM" if signals.by_sigterm else "interrupted"
    for out in outs:
        try:
            meta = load_config(out)
            done = f"{meta['updates_done']} of {meta['spec']['learner']['n_updates']}"
            print(
                f"{how}: {out} keeps its finished chunks ({done} policy "
                "updates); continue with the same command and --resume",
                file=sys.stderr,
            )
        except ResultsError:
            print(
                f"{how} before the first chunk was saved in {out}; start it again "
                "with the same command (add --force if --out holds files)",
                file=sys.stderr,
            )
    raise SystemExit(signals.status())


def _finite(x: float) -> float | None:
    """A summary's number: None (JSON null) for NaN or inf."""
    from aicsm_jax.io import finite_or_none

    return finite_or_none(x)


def _summary(hist, out, spec) -> dict:
    """The JSON summary of one finished study (a joint study: of one part)."""
    from aicsm_jax.analysis import km_median, updates_to_success
    from aicsm_jax.study import fingerprint

    first = updates_to_success(hist["success_rate"])
    # Kaplan-Meier, as the experiments report it: a seed that never
    # succeeded is censored at the budget, not left out (None: beyond it)
    km = km_median(first, budget=hist["success_rate"].shape[1])
    return {
        "out": str(out),
        "fingerprint": fingerprint(spec),
        "final_sp_exp_mean": _finite(hist["sp_exp"][:, -1].mean()),
        "final_success_rate_mean": _finite(hist["success_rate"][:, -1].mean()),
        "seeds_all_success": km["n_succeeded"],
        "seeds": km["n"],
        "median_updates_to_all_success": km["median"],
        "median_updates_to_all_success_ci95": km["ci"],
        "divergence": _divergence_summary(hist, spec, out),
    }


def _run_flag_error(msg: str) -> str:
    """A refusal of the study's spec or learner config, by ``run``'s flags."""
    import dataclasses

    from aicsm_jax import _flags
    from aicsm_jax.learners import LearnerConfig
    from aicsm_jax.study import StudySpec

    fields = {f.name for c in (StudySpec, LearnerConfig) for f in dataclasses.fields(c)}
    legacy = {**_flags.STUDY_LEGACY_FLAGS, **_flags.LEARNER_LEGACY_FLAGS}
    return _flags.flag_error(msg, fields, legacy)
