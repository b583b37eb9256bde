"""experiments/stats.py against known values and the textbook definitions."""

import numpy as np
import pytest

from aicsm_jax.experiments import stats


def test_bootstrap_is_the_percentile_bootstrap_of_the_default_rng():
    rng = np.random.default_rng(1)
    x = rng.normal(3.0, 1.0, 40)
    idx = np.random.default_rng(0).integers(0, x.size, size=(2000, x.size))
    for stat in (np.median, np.mean):
        boot = stat(x[idx], axis=1)
        want = np.quantile(boot, [0.025, 0.975])
        np.testing.assert_allclose(stats.bootstrap_ci(x, stat), want, rtol=1e-12)
    big = rng.normal(3.0, 1.0, 400)
    lo, hi = stats.bootstrap_ci(big, np.median, n_boot=500)
    assert lo < 3.0 < hi and hi - lo < 0.4
    lo_s, hi_s = stats.bootstrap_ci(big[:25], np.median, n_boot=500)
    assert hi_s - lo_s > hi - lo
    assert stats.bootstrap_ci(np.array([2.5])) == (2.5, 2.5)
    with pytest.raises(ValueError, match="shape"):
        stats.bootstrap_ci(np.zeros((2, 2)))


def test_mann_whitney_known_values():
    # No overlap, n = m = 3: U = 0; z = (4.5 - 0.5) / sqrt(9 * 7 / 12 - tie term)
    r = stats.mann_whitney_u(np.array([5.0, 6, 7]), np.array([41.0, 41, 41]))
    var = 9 / 12 * (7 - (27 - 3) / 30)
    z = (4.5 - 0.5) / np.sqrt(var)
    assert r["u"] == 0 and r["p_x_greater"] == 0
    assert r["z"] == pytest.approx(-z)
    from math import erfc, sqrt

    assert r["p"] == pytest.approx(erfc(z / sqrt(2)))
    # Swapping the samples mirrors U and keeps p.
    s = stats.mann_whitney_u(np.array([41.0, 41, 41]), np.array([5.0, 6, 7]))
    assert s["u"] == 9 and s["p"] == pytest.approx(r["p"])
    tied = stats.mann_whitney_u(np.full(4, 3.0), np.full(5, 3.0))
    assert tied["p"] == 1.0 and tied["p_x_greater"] == 0.5


def test_permutation_test_exact_for_small_samples():
    # 3 vs 3: 20 splits; the observed gap 3 is the largest, met by 2 of 20
    # splits in absolute value: p = 2 / 20.
    r = stats.permutation_test(np.array([1.0, 2, 3]), np.array([4.0, 5, 6]))
    assert r["stat"] == pytest.approx(-3.0)
    assert r["p"] == pytest.approx(0.1)
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, 30), rng.normal(0, 1, 30)
    assert stats.permutation_test(a, b, n_perm=500)["p"] > 0.05
    assert stats.permutation_test(a + 2.0, b, n_perm=500)["p"] < 0.01


def test_kaplan_meier_and_median_by_hand():
    # 6 seeds, budget 10: successes at 3, 4, 5, 7; two never (censored at 10).
    first = np.array([3, 5, np.inf, 7, np.inf, 4.0])
    km = stats.kaplan_meier(first, 10)
    assert km["t"] == [3.0, 4.0, 5.0, 7.0]
    np.testing.assert_allclose(km["survival"], [5 / 6, 4 / 6, 3 / 6, 2 / 6])
    assert all(
        lo <= s <= hi
        for lo, s, hi in zip(km["low"], km["survival"], km["high"], strict=True)
    )
    med = stats.km_median(first, 10)
    assert med["median"] == 5.0 and med["n_succeeded"] == 4 and med["n"] == 6
    lo, hi = med["ci"]
    assert lo <= 5.0 and hi is None  # the upper curve never reaches 0.5
    none = stats.km_median(np.full(3, np.inf), 10)
    assert none["median"] is None and none["ci"] == [None, None]


def test_logrank_against_the_hand_computed_statistic():
    # Group x succeeds at 1 and 2, group y at 3 and is censored once: at t = 1,
    # 2, 3 the observed-minus-expected of x and its variance, summed.
    x, y = np.array([1.0, 2.0]), np.array([3.0, np.inf])
    r = stats.logrank(x, y, 5)
    o_e = (1 - 2 / 4) + (1 - 1 / 3) + (0 - 0)
    var = (2 * 2 * 1 * 3) / (16 * 3) + (1 * 2 * 1 * 2) / (9 * 2)
    assert abs(r["stat"]) == pytest.approx(o_e / np.sqrt(var))
    assert 0 < r["p"] < 1
    assert stats.logrank(np.full(2, np.inf), np.full(3, np.inf), 5)["p"] == 1.0
