"""aicsm_jax.batching: one switch between ``vmap`` and ``lax.map``, same results."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax.batching import batch_map, resolve


def test_auto_maps_sequentially_on_the_cpu_only(monkeypatch):
    assert resolve("vmap") == "vmap"
    assert resolve("map") == "map"
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    assert resolve("auto") == "map"
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert resolve("auto") == "vmap"


@pytest.mark.parametrize("mode", ["", "pmap", None, "Map"])
def test_an_unknown_mode_is_refused_by_name(mode):
    with pytest.raises(ValueError, match="batch mode must be"):
        resolve(mode)


@pytest.mark.parametrize(
    ("mode", "batch_size"), [("vmap", None), ("map", None), ("map", 2), ("auto", 3)]
)
def test_every_mode_maps_each_slice_of_a_pytree(mode, batch_size):
    xs = {"a": jnp.arange(5.0), "b": jnp.arange(10.0).reshape(5, 2)}

    def fn(x):
        return {"s": x["a"] + x["b"].sum(), "b2": x["b"] * 2}

    out = batch_map(fn, xs, mode=mode, batch_size=batch_size)
    np.testing.assert_array_equal(out["s"], np.arange(5.0) + [1, 5, 9, 13, 17])
    np.testing.assert_array_equal(out["b2"], 2 * np.arange(10.0).reshape(5, 2))
