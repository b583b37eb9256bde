"""Grids of task parameters in several dimensions.

A task with a vector task parameter (k >= 1 numbers) lists its evaluation grid
tau_eval as ``tau_values`` of shape (K, k): any list of points, or the product
of one set of values per dimension (``product_grid``).
"""

from __future__ import annotations

import numpy as np


def product_grid(*axes) -> np.ndarray:
    """Returns the (K, k) float32 product of k 1-D value sets, K = prod of sizes.

    Row-major: the first dimension varies slowest, so
    ``product_grid([1, 2], [10, 20, 30])`` is
    ``[[1, 10], [1, 20], [1, 30], [2, 10], [2, 20], [2, 30]]``.

    Raises:
      ValueError: for no axes, or an axis that is empty, not 1-D or not finite.
    """
    if not axes:
        raise ValueError("product_grid needs at least one axis")
    arrs = [np.asarray(a, np.float32) for a in axes]
    for j, a in enumerate(arrs):
        if a.ndim != 1 or a.size < 1 or not np.all(np.isfinite(a)):
            raise ValueError(
                f"axis {j} must be a non-empty 1-D array of finite values, got {a}"
            )
    mesh = np.meshgrid(*arrs, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=1)
