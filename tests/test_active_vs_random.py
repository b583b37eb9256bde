"""5.4's censored statistics on hand-made updates-to-success."""

import numpy as np
import pytest

from aicsm_jax.experiments import active_vs_random as avr
from aicsm_jax.experiments import stats


def test_subsample_spread_brackets_the_median_of_5_seed_runs():
    fa = np.array([10.0, 12, 14, 16, 18, 20, 22, np.inf, np.inf, 30])
    rate = np.linspace(0.0, 90.0, 10)
    out = avr.subsample_spread(fa, rate, U=40)
    lo, hi = out["active_median_range"]
    # a 5-seed median is one of the seeds' counts; "never" reads as beyond U
    assert lo >= 10 and (hi is None or hi <= 30)
    rlo, rhi = out["random_rate_at_thesis_update_range_pct"]
    assert 0 <= rlo < rate.mean() < rhi <= 90
    assert avr.subsample_spread(fa[:5], rate[:5], U=40) is None  # too few seeds


def test_km_earlier_needs_lower_survival_everywhere():
    U = 10
    early = stats.kaplan_meier(np.array([2.0, 3, 4, np.inf]), U)
    late = stats.kaplan_meier(np.array([5.0, 6, 7, np.inf]), U)
    assert avr._km_earlier(early, late, U)
    assert not avr._km_earlier(late, early, U)
    assert not avr._km_earlier(early, early, U)  # not earlier than itself
    assert avr._km_step(early, 1) == 1.0
    assert avr._km_step(early, 4) == pytest.approx(0.25)


def test_compare_reports_the_thesis_update_and_after_init_counts():
    U, n_init = 8, 3
    sr_a = np.zeros((6, U))
    sr_a[:, 4:] = 1.0  # every seed succeeds at update 5
    sr_r = np.full((6, U), 0.5)
    res = {
        k: {"success_rate": v, "sp_exp": v}
        for k, v in (("active", sr_a), ("random", sr_r))
    }
    avr.THESIS["active_updates"]["_test"] = 6
    try:
        b = avr.compare(res, 6, U, n_init, "_test")
    finally:
        del avr.THESIS["active_updates"]["_test"]
    assert b["active"]["median"] == 5.0
    assert b["after_init_updates"]["active"]["median"] == 2.0
    assert b["random_success_rate_at_thesis_update_pct"] == pytest.approx(50.0)
    assert b["at_full_success_at_last_update_pct"] == {"active": 100.0, "random": 0.0}
    assert b["logrank"]["p"] < 0.01
    assert b["subsamples"]["active_median_range"] == [5.0, 5.0]
