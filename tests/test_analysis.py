"""analysis: what a study's histories say."""

import numpy as np

import aicsm_jax
from aicsm_jax import learners
from aicsm_jax.analysis import updates_to_success


def test_updates_to_success_first_full_update_per_seed():
    sr = np.array(
        [[0.2, 1.0, 0.5, 1.0], [0.1, 0.5, 0.9, 0.99], [1.0 - 1e-7, 1.0, 1.0, 1.0]]
    )
    np.testing.assert_array_equal(updates_to_success(sr), [2.0, np.inf, 1.0])


def test_updates_to_success_lives_in_analysis_only():
    assert aicsm_jax.updates_to_success is updates_to_success
    assert not hasattr(learners, "updates_to_success")
