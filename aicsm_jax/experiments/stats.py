"""Statistics of the experiments over seeds, on ``scipy.stats``.

Intervals are percentile bootstraps, group comparisons a two-sided Mann-Whitney
U test (normal approximation with tie and continuity corrections) and a
permutation test of a mean gap. "Updates to success" is right-censored: a seed
that never succeeded within the budget only tells that it would need more, so
``kaplan_meier``, ``km_median`` (from ``aicsm_jax.analysis``) and ``logrank``
treat it as censored instead of as a count (``success_stats`` keeps the older
reading, never = budget + 1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

# Kaplan-Meier lives with updates_to_success (below the console script too)
from aicsm_jax.analysis import _sample, censored
from aicsm_jax.analysis import kaplan_meier as kaplan_meier
from aicsm_jax.analysis import km_median as km_median

N_SUBSETS = 2000  # random k-seed subsets behind ``subset_range``


def subsets(n: int, k: int, count: int = N_SUBSETS) -> np.ndarray:
    """(count, k) indices of random k-subsets of n seeds, from a fixed generator
    (``default_rng(0)``), so a report gives the same ranges every time."""
    rng = np.random.default_rng(0)
    return np.stack([rng.choice(n, k, replace=False) for _ in range(count)])


def range95(x: np.ndarray) -> list[float]:
    """The central 95 % range (2.5 and 97.5 % quantiles) of ``x``."""
    return [float(v) for v in np.quantile(x, [0.025, 0.975])]


def bootstrap_ci(
    x: np.ndarray,
    stat: Callable[..., float] = np.median,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` over the samples x (n,).

    Args:
      x: (n,) samples, e.g. one number per seed.
      stat: a numpy reduction taking ``axis`` (np.median, np.mean).
      n_boot: resamples.
      level: confidence level in (0, 1).
      seed: seed of the resampler (``np.random.default_rng``).

    Returns:
      (low, high); a single sample gives (stat, stat).
    """
    x = _sample(x)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    if x.size == 1:
        v = float(stat(x))
        return v, v
    res = stats.bootstrap(
        (x,),
        stat,
        n_resamples=n_boot,
        confidence_level=level,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return float(ci.low), float(ci.high)


def mann_whitney_u(x: np.ndarray, y: np.ndarray) -> dict:
    """Two-sided Mann-Whitney U test of x (n,) against y (m,).

    U counts the pairs with x > y (ties count one half); the p-value is
    ``scipy.stats.mannwhitneyu(..., method="asymptotic")``. If every value is
    tied the test has no information: p = 1.

    Returns:
      dict with ``u`` (for x), ``z`` (signed, continuity-corrected), ``p`` and
      the common-language effect ``p_x_greater`` = U / (n m).
    """
    x, y = _sample(x, "x"), _sample(y, "y")
    n, m = x.size, y.size
    mu = n * m / 2.0
    if np.unique(np.concatenate([x, y])).size < 2:
        return {"u": mu, "z": 0.0, "p": 1.0, "p_x_greater": 0.5}
    res = stats.mannwhitneyu(x, y, alternative="two-sided", method="asymptotic")
    u, p = float(res.statistic), float(min(1.0, res.pvalue))
    z = float(np.sign(u - mu) * stats.norm.isf(p / 2.0))
    return {"u": u, "z": z, "p": p, "p_x_greater": u / (n * m)}


def _mean_gap(a, b, axis=-1):
    return np.mean(a, axis=axis) - np.mean(b, axis=axis)


def permutation_test(
    x: np.ndarray,
    y: np.ndarray,
    stat: Callable[..., float] | None = None,
    n_perm: int = 5000,
    seed: int = 0,
) -> dict:
    """Two-sided permutation test of stat(x, y) (default: mean(x) - mean(y)).

    ``scipy.stats.permutation_test`` with independent samples: exact when the
    samples have at most ``n_perm`` distinct splits, Monte Carlo otherwise.

    Args:
      stat: vectorised statistic ``stat(a, b, axis)``.

    Returns:
      dict with the observed statistic and the p-value.
    """
    x, y = _sample(x, "x"), _sample(y, "y")
    stat = _mean_gap if stat is None else stat
    res = stats.permutation_test(
        (x, y),
        stat,
        permutation_type="independent",
        vectorized=True,
        n_resamples=n_perm,
        alternative="two-sided",
        rng=np.random.default_rng(seed),
    )
    return {"stat": float(res.statistic), "p": float(min(1.0, res.pvalue))}


# ------------------------------------------------------ right-censored counts
def logrank(first_x: np.ndarray, first_y: np.ndarray, budget: int) -> dict:
    """Two-sided log-rank test: do two groups succeed at the same rate?

    Args:
      first_x, first_y: updates to success per seed, inf where censored at
        ``budget``.

    Returns:
      dict with the statistic and p; p = 1 where no seed of either group
      succeeded (nothing to compare).
    """
    x, y = censored(first_x, budget), censored(first_y, budget)
    if not (np.isfinite(first_x).any() or np.isfinite(first_y).any()):
        return {"stat": 0.0, "p": 1.0}
    res = stats.logrank(x, y)
    return {"stat": float(res.statistic), "p": float(res.pvalue)}
