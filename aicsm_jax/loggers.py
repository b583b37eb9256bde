"""A study's per-update metrics to CSV, TensorBoard or Weights & Biases.

Each logger is a ``callback(update, metrics)`` for :func:`aicsm_jax.run_study`
(``metrics`` of :func:`aicsm_jax.progress.update_metrics`; in a joint study one
dict of them per learner folder, logged as ``active/sp_exp``, ...) with a
``close()``. :class:`Loggers` runs several as one callback and closes them::

    with loggers.Loggers.named(["csv", "tensorboard"], out, spec) as log:
        run_study(spec, out, callback=log)

TensorBoard needs ``tensorboardX`` (``pip install 'aicsm-jax[tensorboard]'``)
and W&B needs ``wandb`` (``pip install 'aicsm-jax[wandb]'``); a missing one is
named when the logger is made, before the study runs. The CSV logger needs
nothing: it rewrites ``log.csv`` atomically after every update; a resumed
study continues the rows already there.
"""

from __future__ import annotations

import csv
import importlib
import io
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Protocol

from aicsm_jax.io import UnsafeFileError, open_regular, write_text

NAMES = ("csv", "tensorboard", "wandb")
# The files each named logger writes, inside the study's folder.
CSV_FILE = "log.csv"
TENSORBOARD_DIR = "tensorboard"


class MissingExtraError(ImportError):
    """A logger whose optional package is not installed."""


class LogFileError(ValueError):
    """A ``log.csv`` to continue that is not one this package wrote."""


# A log.csv larger than this is not a study's (a row per update, a few columns).
MAX_LOG_BYTES = 256 * 2**20


class Logger(Protocol):
    def __call__(self, update: int, metrics: dict) -> None: ...

    def close(self) -> None: ...


def flatten(metrics: dict) -> dict[str, float]:
    """``{"sp_exp": x}`` as it is; a joint study's ``{"active": {"sp_exp": x}}``
    as ``{"active/sp_exp": x}``."""
    flat = {}
    for k, v in metrics.items():
        if isinstance(v, dict):
            flat.update({f"{k}/{name}": float(x) for name, x in v.items()})
        else:
            flat[k] = float(v)
    return flat


def _require(module: str, extra: str, what: str):
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingExtraError(
            f"the {what} logger needs {module}, which is not installed: "
            f"pip install 'aicsm-jax[{extra}]'"
        ) from e


class CSVLogger:
    """One row per policy update: ``update`` and the metrics, as columns.

    Args:
      path: the CSV file, rewritten (atomically) after every update.
      keep: keep the rows already in it (a resumed study logs from its next
        update on; an update logged again replaces its row); False: the first
        update starts the file afresh.
    """

    def __init__(self, path: str | os.PathLike, keep: bool = True):
        self.path = Path(path)
        self.rows: dict[int, dict[str, float]] = {}
        self.columns: list[str] = []
        if keep and os.path.lexists(self.path):
            self._read()

    def _read(self) -> None:
        """The rows of the log to continue; LogFileError for anything else (a
        bad row, binary content, a folder or special file in its place)."""
        bad = (
            f"{self.path} is not a log this package wrote; move it away (or "
            "remove it) to start the log afresh"
        )
        try:
            with open_regular(self.path, "rb") as f:
                if os.fstat(f.fileno()).st_size > MAX_LOG_BYTES:
                    raise LogFileError(f"{bad}: it is too large")
                text = f.read().decode("utf-8")
            reader = csv.DictReader(io.StringIO(text, newline=""))
            for i, row in enumerate(reader, start=2):
                if None in row or None in row.values() or "update" not in row:
                    raise LogFileError(f"{bad}: line {i} does not fit its header")
                u = int(row.pop("update"))
                self.rows[u] = {k: float(v) for k, v in row.items() if v != ""}
                self._add_columns(self.rows[u])
        except LogFileError:
            raise
        except UnsafeFileError as e:
            raise LogFileError(f"{bad}: {e}") from None
        except (OSError, ValueError, csv.Error) as e:  # UnicodeDecodeError too
            raise LogFileError(f"{bad} ({type(e).__name__}: {e})") from None

    def _add_columns(self, row: dict) -> None:
        self.columns += [k for k in row if k not in self.columns]

    def __call__(self, update: int, metrics: dict) -> None:
        row = flatten(metrics)
        self.rows.setdefault(int(update), {}).update(row)
        self._add_columns(row)
        buf = io.StringIO()
        w = csv.DictWriter(buf, ["update", *self.columns], lineterminator="\n")
        w.writeheader()
        for u in sorted(self.rows):
            w.writerow({"update": u, **self.rows[u]})
        write_text(self.path, buf.getvalue())

    def close(self) -> None:
        pass


class TensorBoardLogger:
    """Scalars ``sp_exp``, ``success_rate``, ... at step = policy update, in an
    event file under ``logdir`` (tensorboardX; opened at the first update)."""

    def __init__(self, logdir: str | os.PathLike):
        self._tbx = _require("tensorboardX", "tensorboard", "tensorboard")
        self.logdir = Path(logdir)
        self._writer = None

    def __call__(self, update: int, metrics: dict) -> None:
        if self._writer is None:
            self._writer = self._tbx.SummaryWriter(str(self.logdir))
        for tag, value in flatten(metrics).items():
            self._writer.add_scalar(tag, value, int(update))
        self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class WandbLogger:
    """A W&B run with the metrics against ``update`` (its x axis).

    The run starts at the first update. ``WANDB_MODE=offline`` keeps it on
    disk (``wandb sync`` uploads it later); ``WANDB_PROJECT`` and
    ``WANDB_DIR``, where set, override ``project`` and ``dir``.

    Args:
      dir: folder under which wandb writes its ``wandb/`` run files.
      config: recorded as the run's config (e.g. ``spec.to_json()``).
      name: the run's name (default: W&B's own).
      project: the W&B project (default: ``"aicsm-jax"``).
    """

    def __init__(
        self,
        dir: str | os.PathLike,
        config: dict | None = None,
        name: str | None = None,
        project: str = "aicsm-jax",
    ):
        self._wandb = _require("wandb", "wandb", "wandb")
        self.kwargs: dict[str, Any] = {
            "project": os.environ.get("WANDB_PROJECT", project),
            "dir": os.environ.get("WANDB_DIR", str(dir)),
            "config": config or {},
            "name": name,
        }
        self.run = None

    def __call__(self, update: int, metrics: dict) -> None:
        if self.run is None:
            Path(self.kwargs["dir"]).mkdir(parents=True, exist_ok=True)
            self.run = self._wandb.init(**self.kwargs)
            # every metric against "update": the learners of a joint study that
            # resume from different updates log out of step order
            self.run.define_metric("update")
            self.run.define_metric("*", step_metric="update")
        self.run.log({"update": int(update), **flatten(metrics)})

    def close(self) -> None:
        if self.run is not None:
            self.run.finish()
            self.run = None


class Loggers:
    """Several loggers as one ``callback(update, metrics)``; closes them all."""

    def __init__(self, loggers: Iterable[Logger]):
        self.loggers = list(loggers)

    @classmethod
    def named(
        cls,
        names: Iterable[str],
        out_dir: str | os.PathLike,
        spec=None,
        resume: bool = False,
    ) -> Loggers:
        """The loggers ``names`` (of :data:`NAMES`) writing into the study's
        folder: ``log.csv``, ``tensorboard/``, ``wandb/``.

        Args:
          names: e.g. ``["csv", "wandb"]``; repeated names count once.
          out_dir: the study's folder.
          spec: the :class:`~aicsm_jax.StudySpec`, recorded as W&B's config.
          resume: the study resumes: ``log.csv`` keeps its rows (else a study
            started afresh, ``force`` included, starts it afresh too).

        Raises:
          ValueError: a name not in :data:`NAMES`.
          MissingExtraError: a logger's package is not installed.
        """
        out = Path(out_dir)
        make: dict[str, Callable[[], Logger]] = {
            "csv": lambda: CSVLogger(out / CSV_FILE, keep=resume),
            "tensorboard": lambda: TensorBoardLogger(out / TENSORBOARD_DIR),
            "wandb": lambda: WandbLogger(
                out,
                config=None if spec is None else spec.to_json(),
                name=out.resolve().name,
            ),
        }
        names = list(dict.fromkeys(names))
        bad = [n for n in names if n not in make]
        if bad:
            raise ValueError(f"loggers are {list(NAMES)}, got {bad}")
        return cls(make[n]() for n in names)

    def __call__(self, update: int, metrics: dict) -> None:
        for log in self.loggers:
            log(update, metrics)

    def close(self) -> None:
        for log in self.loggers:
            log.close()

    def __enter__(self) -> Loggers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
