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
        hit = [t for t, s in zip(km["t"], curve, strict=True) if s <= 0.5]
        return float(hit[0]) if hit else None

    return {
        "median": cross(km["survival"]),
        "ci": [cross(km["low"]), cross(km["high"])],
        "n_succeeded": int(np.isfinite(_sample(first, "first")).sum()),
        "n": int(np.asarray(first).size),
    }


# A study stops where more than this share of one update's rollouts (PoWER's
# and the evaluation's, over all its seeds) diverged, unless told to go on
# (docs/design.md, "Diverged rollouts", says how it was set).
MAX_DIVERGED_SHARE = 0.01


def diverged_per_update(diverged_power, diverged_eval, n_rollouts: int) -> dict:
    """Per policy update, the diverged rollouts of a study's seeds.

    Args:
      diverged_power: (S, U, K) int, diverged PoWER rollouts per task parameter.
      diverged_eval: (S, U, K) bool, diverged evaluations of the CSM.
      n_rollouts: PoWER rollouts per update and seed (N).

    Returns:
      ``power``, ``evaluation`` (U,) counts, ``per_tau`` (U, K) both summed,
      ``rollouts`` (the S (N + K) rollouts of one update) and ``share`` (U,).
    """
    p = np.asarray(diverged_power, np.int64)
    e = np.asarray(diverged_eval).astype(np.int64)
    S, _, K = e.shape
    rollouts = S * (int(n_rollouts) + K)
    power, evaluation = p.sum(axis=(0, 2)), e.sum(axis=(0, 2))
    return {
        "power": power,
        "evaluation": evaluation,
        "per_tau": p.sum(axis=0) + e.sum(axis=0),
        "rollouts": rollouts,
        "share": (power + evaluation) / rollouts,
    }


def divergence_totals(hist: dict, n_rollouts: int, tau_values=None) -> dict:
    """A study's diverged rollouts in total, as the summaries and reports give them.

    Args:
      hist: the arrays of ``load_results`` (or ``run_study``), with
        ``diverged_power`` and ``diverged_eval``.
      n_rollouts: PoWER rollouts per update and seed.
      tau_values: the (K,) or (K, k) grid (default: ``hist["tau_values"]``).

    Returns:
      ``rollouts`` (all of the study's, PoWER's and the evaluation's),
      ``diverged``, ``diverged_power``, ``diverged_eval``, ``max_update_share``
      (the largest share of one update's rollouts), ``first_update`` (1-based,
      None: none diverged) and ``taus`` (the task parameters where any
      diverged; grid indices without a grid); all None where the results were
      written before divergence was recorded.
    """
    keys = ("diverged_power", "diverged_eval")
    if not all(k in hist for k in keys) or not hist.get("divergence_recorded", True):
        return {
            k: None
            for k in (
                "rollouts",
                "diverged",
                "diverged_power",
                "diverged_eval",
                "max_update_share",
                "first_update",
                "taus",
            )
        }
    d = diverged_per_update(hist["diverged_power"], hist["diverged_eval"], n_rollouts)
    count = d["power"] + d["evaluation"]
    any_ = np.flatnonzero(count)
    return {
        "rollouts": int(d["rollouts"] * count.size),
        "diverged": int(count.sum()),
        "diverged_power": int(d["power"].sum()),
        "diverged_eval": int(d["evaluation"].sum()),
        "max_update_share": float(d["share"].max()) if count.size else 0.0,
        "first_update": int(any_[0]) + 1 if any_.size else None,
        "taus": _taus_at(np.flatnonzero(d["per_tau"].sum(axis=0)), tau_values, hist),
    }


def power_divergence_totals(curves, n_rollouts: int, taus) -> dict:
    """``divergence_totals`` of PoWER runs (``power_curves.PowerCurves`` with
    leaves (U+1, S, T), T the task parameters ``taus``): per update each run's
    ``n_rollouts`` and its mean policy's evaluation; the demonstration's
    evaluation (index 0) is counted with update 1."""
    ev = np.asarray(curves.diverged).astype(np.int64)  # (U+1, S, T)
    pw = np.asarray(curves.diverged_rollouts, np.int64)
    runs = ev.shape[1] * ev.shape[2]
    per_update = ev[1:].sum(axis=(1, 2)) + pw[1:].sum(axis=(1, 2))
    per_update[:1] += ev[0].sum()
    share = per_update / (runs * (int(n_rollouts) + 1))
    any_ = np.flatnonzero(per_update)
    where = np.flatnonzero(ev.sum(axis=(0, 1)) + pw.sum(axis=(0, 1)))
    return {
        "rollouts": int(runs * (1 + per_update.size * (int(n_rollouts) + 1))),
        "diverged": int(per_update.sum()),
        "diverged_power": int(pw.sum()),
        "diverged_eval": int(ev.sum()),
        "max_update_share": float(share.max()) if share.size else 0.0,
        "first_update": int(any_[0]) + 1 if any_.size else None,
        "taus": np.asarray(taus)[where].tolist(),
    }


def _taus_at(idx: np.ndarray, tau_values, hist: dict) -> list:
    """The task parameters at grid indices ``idx`` (the indices without a grid)."""
    grid = hist.get("tau_values") if tau_values is None else tau_values
    if grid is None:
        return idx.tolist()
    return np.asarray(grid)[idx].tolist()
