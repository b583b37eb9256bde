"""What a study's histories say: read from the arrays ``load_results`` returns.

"Updates to success" is right-censored: a seed that never succeeded within the
budget only tells that it would need more, so ``kaplan_meier`` and
``km_median`` treat it as censored instead of as a count. scipy is imported
only by the functions that use it.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy import stats


def updates_to_success(history_success: np.ndarray) -> np.ndarray:
    """Per seed, the first policy update (1-based) at which every task succeeds.

    Args:
      history_success: (S, U) success rates.

    Returns:
      (S,) float array, ``inf`` where the CSM never succeeded everywhere.
    """
    sr = np.asarray(history_success)
    full = sr >= 1.0 - 1e-6
    return np.where(full.any(axis=1), full.argmax(axis=1) + 1.0, np.inf)


def _sample(x, name: str = "x") -> np.ndarray:
    x = np.asarray(x, float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"expected {name} of shape (n,) with n >= 1, got {x.shape}")
    return x


# ------------------------------------------------------ right-censored counts
def censored(first: np.ndarray, budget: int) -> stats.CensoredData:
    """Updates to success per seed as right-censored data (inf: censored at budget)."""
    from scipy import stats

    first = _sample(first, "first")
    ok = np.isfinite(first)
    return stats.CensoredData(
        uncensored=first[ok], right=np.full(int((~ok).sum()), float(budget))
    )


def kaplan_meier(first: np.ndarray, budget: int) -> dict:
    """Kaplan-Meier estimate of P(not yet succeeded after t updates).

    Args:
      first: (n,) updates to success per seed, inf where the seed never
        succeeded within ``budget`` updates (censored there).
      budget: policy updates every seed ran.

    Returns:
      dict of lists: ``t`` (updates at which a seed succeeded), ``survival``
      and its 95 % pointwise interval ``low``, ``high`` (log-log transform).
    """
    from scipy import stats

    first = _sample(first, "first")
    ok = np.isfinite(first)
    if not ok.any():
        return {"t": [], "survival": [], "low": [], "high": []}
    sf = stats.ecdf(censored(first, budget)).sf
    with warnings.catch_warnings():
        # Undefined where the survival is 0 or 1; those ends are set below.
        warnings.filterwarnings("ignore", "The confidence interval is undefined")
        ci = sf.confidence_interval(0.95, method="log-log")
    keep = np.isin(sf.quantiles, np.unique(first[ok]))
    return {
        "t": sf.quantiles[keep].tolist(),
        "survival": sf.probabilities[keep].tolist(),
        "low": np.nan_to_num(ci.low.probabilities[keep], nan=0.0).tolist(),
        "high": np.nan_to_num(ci.high.probabilities[keep], nan=1.0).tolist(),
    }


def km_median(first: np.ndarray, budget: int) -> dict:
    """Median updates to success from the Kaplan-Meier curve, with a 95 % interval.

    The median is the first t where the survival drops to 0.5 or below; the
    interval's ends are where the pointwise interval's upper and lower curves
    do (Brookmeyer-Crowley). ``None`` means beyond the budget.
    """
    km = kaplan_meier(first, budget)

    def cross(curve):
        hit = [t for t, s in zip(km["t"], curve) if s <= 0.5]
        return float(hit[0]) if hit else None

    return {
        "median": cross(km["survival"]),
        "ci": [cross(km["low"]), cross(km["high"])],
        "n_succeeded": int(np.isfinite(_sample(first, "first")).sum()),
        "n": int(np.asarray(first).size),
    }
