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


def test_km_behind_names_the_updates_where_the_curves_cross():
    U = 10
    a = stats.kaplan_meier(np.array([1.0, 6, 6, 6]), U)  # one early, rest late
    r = stats.kaplan_meier(np.array([3.0, 3, 4, np.inf]), U)
    assert avr._km_behind(a, r, U) == [3, 4, 5]
    assert not avr._km_earlier(a, r, U)
    assert avr._km_behind_text(a, r, U).endswith("updates 3, 4, 5")
    assert avr._km_behind_text(r, r, U) == "active's curve is never below random's"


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


@pytest.mark.parametrize("k", [None, 2])
def test_outcome_analysis_counts_practice_per_grid_point(k):
    """The share of updates per task parameter, on a 1-D grid and on a grid of
    2-D points (basketball2d), against a direct count."""
    rng = np.random.default_rng(0)
    grid = np.arange(6.0)
    if k is not None:
        grid = np.stack([grid, 10 + grid % 2], 1)
    idx = rng.integers(0, len(grid), size=(4, 9))  # 4 seeds x 9 updates
    sr = np.tile(np.linspace(0, 1, 9), (4, 1))
    sr[0, -1] = 0.0  # seed 0 ends stuck
    res = {"active": {"success_rate": sr, "task": grid[idx], "tau_values": grid}}
    out = avr.outcome_analysis(res, n_init=2)["active"]
    later = idx[:, 2:]
    want_all = [float(np.mean(later == i)) for i in range(len(grid))]
    want_stuck = [float(np.mean(later[0] == i)) for i in range(len(grid))]
    np.testing.assert_allclose(out["practised_share"]["all"], want_all)
    np.testing.assert_allclose(out["practised_share"]["stuck"], want_stuck)
    assert out["stuck_pct"] == 25.0
    fig = avr.outcome_figure({"active": out}, "t", 4)  # draws either grid
    assert len(fig.axes[1].lines) >= 1


def test_random_orders_are_compared_at_the_thesis_three_runs():
    """5.1.2: the share and fastest success that 3-seed runs of ours report."""
    from aicsm_jax.experiments import optimum_learners as ol

    first = np.array([10.0, 20, np.inf, np.inf, np.inf, np.inf, np.inf, np.inf])
    sub = ol.subset_spread(first, U=54)
    lo, hi = sub["success_pct_range"]
    assert lo == 0 and hi == pytest.approx(200 / 3)  # never all 3 of 2 successes
    flo, fhi = sub["fastest_range"]
    assert flo == 10 and fhi == 20  # only the two successes can be fastest
    assert ol.subset_spread(first[:3], U=54) is None
    assert ol.subset_spread(np.full(5, np.inf), U=54)["fastest_range"] is None
