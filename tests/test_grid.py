"""aicsm_jax.tasks.grid: the product grid of task parameters, row-major."""

import numpy as np
import pytest

from aicsm_jax.tasks.grid import product_grid


def test_the_first_dimension_varies_slowest():
    g = product_grid([1, 2], [10, 20, 30])
    want = [[1, 10], [1, 20], [1, 30], [2, 10], [2, 20], [2, 30]]
    np.testing.assert_array_equal(g, want)
    assert g.dtype == np.float32 and g.shape == (6, 2)


def test_one_axis_is_a_column_and_three_multiply():
    np.testing.assert_array_equal(product_grid([0.5, 1.5]), [[0.5], [1.5]])
    g = product_grid([0, 1], [0, 1, 2], [5])
    assert g.shape == (6, 3)
    assert {tuple(r) for r in g} == {(a, b, 5) for a in (0, 1) for b in (0, 1, 2)}


@pytest.mark.parametrize(
    "axes",
    [(), ([],), ([1.0], [[1.0, 2.0]]), ([1.0, np.nan],), ([np.inf],)],
    ids=["none", "empty", "2-d", "nan", "inf"],
)
def test_bad_axes_are_refused(axes):
    with pytest.raises(ValueError, match="axis|at least one"):
        product_grid(*axes)
