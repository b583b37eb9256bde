"""What a study's histories say: read from the arrays ``load_results`` returns."""

from __future__ import annotations

import numpy as np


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
