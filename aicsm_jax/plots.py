"""Figures of studies: numpy + matplotlib only; takes arrays, never traces."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

_COLORS = ["tab:blue", "0.45", "tab:orange", "tab:green", "tab:red", "tab:purple"]


def _label(meta: dict) -> str:
    spec = meta["spec"]
    lr = spec["learner"]
    return f"{spec['task']} / {lr['learner']} ({spec['n_seeds']} seeds)"


def mean_band(ax, y: np.ndarray, label: str, color: str) -> None:
    """Draws mean over seeds with a +-1 std band; ``y`` is (S, U)."""
    x = np.arange(1, y.shape[1] + 1)
    m, s = y.mean(axis=0), y.std(axis=0)
    ax.plot(x, m, color=color, label=label, lw=2)
    ax.fill_between(x, m - s, m + s, color=color, alpha=0.2, lw=0)


def plot_studies(
    results: Sequence[dict], out_dir: str | Path, metric: str = "sp_exp"
) -> list[Path]:
    """Writes the comparison figures of several studies; returns their paths.

    Args:
      results: outputs of :func:`aicsm_jax.study.load_results`.
      out_dir: folder for the PNG files.
      metric: ``sp_exp`` (eq. 41 rewards, as the thesis's Figs. 22-23) or ``sp_lin``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, r in enumerate(results):
        mean_band(
            ax, np.asarray(r[metric]), _label(r["meta"]), _COLORS[i % len(_COLORS)]
        )
    ax.set_xlabel("policy updates")
    ax.set_ylabel(
        "skill performance" + (" (eq. 41)" if metric == "sp_exp" else " (eq. 44)")
    )
    ax.set_title("Skill performance (mean +- 1 std over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "skill_performance.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, r in enumerate(results):
        mean_band(
            ax,
            100 * np.asarray(r["success_rate"]),
            _label(r["meta"]),
            _COLORS[i % len(_COLORS)],
        )
    ax.set_xlabel("policy updates")
    ax.set_ylabel("task parameters with success (%)")
    ax.set_ylim(-5, 105)
    ax.set_title("Success rate of the CSM over tau_eval")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "success_rate.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), squeeze=False)
    for ax, r in zip(axes[0], results):
        taus = np.asarray(r["tau_values"])
        task = np.asarray(r["task"])  # (S, U)
        counts = np.stack([(task == t).sum(axis=0) for t in taus])  # (K, U)
        ax.imshow(
            counts,
            aspect="auto",
            origin="lower",
            cmap="Blues",
            extent=(
                0.5,
                task.shape[1] + 0.5,
                taus[0] - 0.5 * _step(taus),
                taus[-1] + 0.5 * _step(taus),
            ),
        )
        ax.set_xlabel("policy updates")
        ax.set_ylabel(f"task parameter practised ({r['meta']['spec']['task']})")
        ax.set_title(_label(r["meta"]), fontsize=9)
    fig.tight_layout()
    paths.append(out / "tasks_practised.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def _step(taus: np.ndarray) -> float:
    return float(np.diff(taus).mean()) if taus.size > 1 else 1.0
