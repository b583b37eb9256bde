"""``aicsm-jax plot`` and ``export``: what finished studies hold, as figures or
as tidy rows. A results folder never runs code: these commands import no task."""

from __future__ import annotations

import sys

from aicsm_jax.console.errors import check_not_study_file, check_out, fail, os_error


def cmd_plot(args) -> int:
    """``aicsm-jax plot``: the figures of finished studies; their paths on stdout."""
    from aicsm_jax.plots import plot_studies
    from aicsm_jax.study import ResultsError, load_results

    check_out(args.out)
    try:
        results = [load_results(d, allow_incomplete=args.partial) for d in args.dirs]
    except ResultsError as e:
        fail(str(e))
    out = args.out or args.dirs[0]
    try:
        paths = plot_studies(results, out, metric=args.metric, units=_units(results))
    except OSError as e:
        fail(f"cannot write the figures into {out}: {os_error(e)}")
    for p in paths:
        print(p)
    return 0


def _units(results: list[dict]) -> str | None:
    """The task parameter's unit of a user task's studies, for the figures'
    labels: what the study recorded (``task_units`` of its config); None for
    a built-in task (plots knows them) or a study that recorded none (its
    factory is never imported to ask: a results folder runs no code)."""
    from aicsm_jax.tasks import TASK_NAMES, protocol

    meta = results[0]["meta"]
    spec = meta["spec"]
    if isinstance(spec["task"], str) and spec["task"] in TASK_NAMES:
        return None
    if isinstance(meta.get("task_units"), str):
        return meta["task_units"][:40]
    if protocol.is_factory(spec["task"]):
        # A results folder never runs code (tasks.load_recorded_task's gate):
        # a user task's figures go without units rather than import its module.
        print(
            f"note: the labels carry no units: the study's task {spec['task']!r} "
            "is user code, which plot does not import",
            file=sys.stderr,
        )
    return None


def cmd_export(args) -> int:
    """``aicsm-jax export``: the studies' tidy rows as one CSV (stdout or --out)."""
    from aicsm_jax import export
    from aicsm_jax.study import ResultsError, load_results

    check_out(args.out)
    check_not_study_file(args.out)
    try:
        results = [load_results(d, allow_incomplete=args.partial) for d in args.dirs]
    except ResultsError as e:
        fail(str(e))
    try:
        heads = [",".join(export.columns(r)) for r in results]
    except ValueError as e:
        fail(str(e))
    other = next((i for i, h in enumerate(heads) if h != heads[0]), None)
    if other is not None:  # one CSV has one header: tau of one dimension
        fail(
            "cannot export these studies into one CSV: their columns differ "
            f"({args.dirs[0]}: {heads[0]}; {args.dirs[other]}: {heads[other]}); "
            "export them one at a time"
        )
    parts = [export.to_csv(r) for r in results]
    text = parts[0] + "".join(p.split("\n", 1)[1] for p in parts[1:])
    if args.out is None:
        try:
            sys.stdout.write(text)
            sys.stdout.flush()
        except BrokenPipeError:  # e.g. `| head`: the reader has all it wanted
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    from aicsm_jax.io import write_text

    try:
        write_text(args.out, text)
    except OSError as e:
        fail(f"cannot write --out {args.out}: {os_error(e)}")
    print(args.out)
    return 0
