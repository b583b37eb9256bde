"""Figures of studies: numpy + matplotlib only; takes arrays, never traces."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

_COLORS = ["tab:blue", "0.45", "tab:orange", "tab:green", "tab:red", "tab:purple"]

FORMATS = ("png", "pdf", "svg")
BANDS = ("std", "ci95")

# What the built-in tasks' parameter is, for axis labels (their units: cm).
_TAU_WHAT = {"ball_in_cup": "string length", "basketball": "basket distance"}
_BUILTIN_UNITS = {"ball_in_cup": "cm", "basketball": "cm", "toy": "cm"}
_BAND_TEXT = {"std": "mean ± 1 std over seeds", "ci95": "mean and 95 % CI over seeds"}


def subplots(*args, figsize=None, layout=None, **kw):
    """``matplotlib.pyplot.subplots`` without pyplot: a ``Figure`` on an Agg
    canvas of its own, and its axes. Nothing here picks
    or switches matplotlib's backend, so importing this module leaves a
    notebook's or a GUI's backend as it was, and the figures need no
    ``plt.close``."""
    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)  # its own canvas: fig.canvas.draw() renders
    return fig, fig.subplots(*args, **kw)


def _task_name(meta: dict) -> str:
    task = meta["spec"]["task"]  # a name, or the record of a task object
    return str(task.get("name")) if isinstance(task, dict) else str(task)


def _label(meta: dict) -> str:
    spec = meta["spec"]
    lr = spec["learner"]
    return f"{_task_name(meta)} / {lr['learner']} ({spec['n_seeds']} seeds)"


def tau_label(task: str, units: str | None = None) -> str:
    """Returns the axis label of a task's parameter, with its unit.

    Args:
      task: the task's name (a study spec's ``task``).
      units: the task's ``units`` (protocol attribute); None: a built-in
        task's own, and none for another task.
    """
    units = units or _BUILTIN_UNITS.get(task)
    what = _TAU_WHAT.get(task, "task parameter")
    return rf"{what} $\tau$" + (f" ({units})" if units else "")


def update_axis(ax, label: str = "policy updates") -> None:
    """Labels ``ax``'s x axis as policy updates, with integer ticks."""
    ax.set_xlabel(label)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def mean_band(
    ax,
    y: np.ndarray,
    label: str,
    color: str,
    *,
    band: str = "std",
    clip: tuple[float, float] | None = None,
) -> None:
    """Draws the mean over seeds with a band; ``y`` is (S, U), update 1..U on x.

    Args:
      ax: matplotlib axes.
      y: (S, U) values of S seeds after each of U updates.
      label, color: the line's legend entry and colour.
      band: ``std`` (mean +- 1 std, the thesis's Figs. 22-23) or ``ci95`` (a
        95 % confidence interval of the mean, normal approximation:
        1.96 std / sqrt(S)).
      clip: (low, high) limits of the band, e.g. (0, 1) for success rates or
        eq. (41) rewards, which cannot leave them; None: unclipped.
    """
    if band not in BANDS:
        raise ValueError(f"band must be one of {BANDS}, got {band!r}")
    y = np.asarray(y, float)
    if y.ndim != 2:
        raise ValueError(f"y must be (seeds, updates), got shape {y.shape}")
    x = np.arange(1, y.shape[1] + 1)
    m, s = y.mean(axis=0), y.std(axis=0)
    half = s if band == "std" else 1.96 * s / np.sqrt(y.shape[0])
    lo, hi = m - half, m + half
    if clip is not None:
        lo, hi = np.clip(lo, *clip), np.clip(hi, *clip)
    ax.plot(x, m, color=color, label=label, lw=2)
    ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)


def save(
    fig, out: Path, name: str, formats: Sequence[str], dpi: int = 150
) -> list[Path]:
    """Writes ``fig`` as ``out/name.<fmt>`` for each format; returns the paths."""
    from aicsm_jax.io import atomic_write

    paths = []
    for fmt in formats:
        paths.append(out / f"{name}.{fmt}")
        # beside, then renamed: never through a link planted at the name
        atomic_write(paths[-1], lambda f, fmt=fmt: fig.savefig(f, format=fmt, dpi=dpi))
    return paths


def _check_formats(formats: Sequence[str] | str) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    formats = tuple(f.lower().lstrip(".") for f in formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ValueError(f"formats must be among {FORMATS}, got {list(formats)}")
    return formats


# A figure's temporary file untouched this long was left by a killed plot.
STALE_TMP_S = 600.0


def plot_studies(
    results: Sequence[dict],
    out_dir: str | Path,
    metric: str = "sp_exp",
    *,
    formats: Sequence[str] | str = ("png",),
    band: str = "std",
    units: str | None = None,
) -> list[Path]:
    """Writes the comparison figures of several studies; returns their paths.

    Three figures, each in every format: ``skill_performance``,
    ``success_rate`` and ``tasks_practised`` (how many seeds practised each
    task parameter in each update).

    Args:
      results: outputs of :func:`aicsm_jax.study.load_results`.
      out_dir: folder for the figures.
      metric: ``sp_exp`` (eq. 41 rewards, as the thesis's Figs. 22-23) or ``sp_lin``.
      formats: any of ``png``, ``pdf``, ``svg``.
      band: ``std`` (+- 1 std over seeds) or ``ci95`` (95 % CI of the mean).
      units: the task parameter's unit (the task's ``units``) for a task that
        is not built in; None: a built-in task's own.
    """
    formats = _check_formats(formats)
    figures = {
        "skill_performance": skill_performance_figure(results, metric, band=band),
        "success_rate": success_rate_figure(results, band=band),
        "tasks_practised": tasks_practised_figure(results, units=units),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from aicsm_jax.io import remove_stale_tmp

    # what a killed plot left (no folder lock here: a figure untouched for
    # STALE_TMP_S is no running plot's)
    names = tuple(f"{n}.{fmt}" for n in figures for fmt in formats)
    remove_stale_tmp(out, names, older_than=STALE_TMP_S)
    paths = []
    for name, fig in figures.items():
        paths += save(fig, out, name, formats)
    return paths


def skill_performance_figure(
    results: Sequence[dict], metric: str = "sp_exp", *, band: str = "std"
):
    """Returns the figure of skill performance over updates, one line per study."""
    if metric not in ("sp_exp", "sp_lin"):
        raise ValueError(f"metric must be 'sp_exp' or 'sp_lin', got {metric!r}")
    _check_results(results)
    fig, ax = subplots(figsize=(7, 4.2), layout="constrained")
    for i, r in enumerate(results):
        mean_band(
            ax,
            np.asarray(r[metric]),
            _label(r["meta"]),
            _COLORS[i % len(_COLORS)],
            band=band,
            # eq. (41) rewards lie in [0, 1]; eq. (44) rewards are unbounded.
            clip=(0.0, 1.0) if metric == "sp_exp" else None,
        )
    update_axis(ax)
    ax.set_ylabel(
        "skill performance SP, "
        + ("eq. (41) reward" if metric == "sp_exp" else "eq. (44) reward")
    )
    ax.set_title(f"Skill performance ({_BAND_TEXT[band]})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def success_rate_figure(results: Sequence[dict], *, band: str = "std"):
    """Returns the figure of the CSM's success rate over updates (%)."""
    _check_results(results)
    fig, ax = subplots(figsize=(7, 4.2), layout="constrained")
    for i, r in enumerate(results):
        mean_band(
            ax,
            100 * np.asarray(r["success_rate"]),
            _label(r["meta"]),
            _COLORS[i % len(_COLORS)],
            band=band,
            clip=(0.0, 100.0),
        )
    update_axis(ax)
    ax.set_ylabel(r"task parameters in $\tau_\mathrm{eval}$ with success (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(f"Success rate of the CSM ({_BAND_TEXT[band]})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def tasks_practised_figure(results: Sequence[dict], units: str | None = None):
    """Returns the figure of how many seeds practised each tau in each update.

    One panel per study, on one colour scale (0 to the largest count), with a
    colour bar. For a vector task parameter ((K, k) grid) the rows are the
    grid's points in its order (their index). ``units``: as ``plot_studies``.
    """
    _check_results(results)
    n = len(results)
    counts = [_practised(r) for r in results]
    vmax = max(1, max(int(c.max()) for c in counts))
    fig, axes = subplots(
        1, n, figsize=(4.2 * n + 0.8, 3.8), squeeze=False, layout="constrained"
    )
    for ax, r, c in zip(axes[0], results, counts, strict=True):
        taus = np.asarray(r["tau_values"])
        if taus.ndim == 2:  # a vector tau: one row per grid point, by index
            taus = np.arange(len(taus), dtype=float)
        step = _step(taus)
        im = ax.imshow(
            c,
            aspect="auto",
            origin="lower",
            cmap="Blues",
            vmin=0,
            vmax=vmax,
            interpolation="nearest",
            extent=(0.5, c.shape[1] + 0.5, taus[0] - 0.5 * step, taus[-1] + 0.5 * step),
        )
        update_axis(ax)
        if np.ndim(r["tau_values"]) == 2:
            ax.set_ylabel("task parameter (grid index)")
        else:
            ax.set_ylabel(tau_label(_task_name(r["meta"]), units))
        ax.set_title(_label(r["meta"]), fontsize=9)
    cbar = fig.colorbar(im, ax=axes[0].tolist(), shrink=0.9)
    cbar.set_label("seeds practising it")
    cbar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    return fig


def _check_results(results: Sequence[dict]) -> None:
    if not results:
        raise ValueError("no results to plot")


def _practised(r: dict) -> np.ndarray:
    """(K, U) number of seeds that practised tau_values[k] in update u."""
    taus = np.asarray(r["tau_values"], float)
    task = np.asarray(r["task"], float)  # (S, U), or (S, U, k) for a vector tau
    if taus.ndim == 2:
        same = np.isclose(task[None], taus[:, None, None, :]).all(axis=-1)
        return same.sum(axis=1)
    return np.isclose(task[None], taus[:, None, None]).sum(axis=1)


def _step(taus: np.ndarray) -> float:
    return float(np.diff(taus).mean()) if taus.size > 1 else 1.0
