"""Shared type aliases."""

import jax

Array = jax.Array
