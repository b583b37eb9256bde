"""Small dense linear algebra that stays out of jaxlib's LAPACK kernels on the CPU.

Under ``vmap``, ``jnp.linalg.cholesky`` (and ``solve``) on the CPU is jaxlib's
batched LAPACK kernel, which splits the batch over XLA's intra-op thread pool
(``ParallelBatchMap``) and waits for it. Two da Silva studies hung there for
good, the kernel waiting and every pool thread idle (2026-12-13; single-
threaded Eigen did not prevent it). The matrices here are small (a GP of tens
of points, a 4x4 Levenberg-Marquardt step), so on the CPU they are factored by
a loop of plain XLA ops; the same results to rounding (tests/test_gp.py).
GPUs keep cuSOLVER.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from aicsm_jax._types import Array


def cholesky_loop(a: Array) -> Array:
    """Lower Cholesky factor of a (n, n) by columns (Cholesky-Crout), in XLA ops.

    Column j: L_jj = sqrt(a_jj - |L_j,:j|^2), L_ij = (a_ij - L_i,:j . L_j,:j) / L_jj.
    A matrix that is not positive definite gives NaN, as LAPACK's does.
    """
    n = a.shape[-1]
    idx = jnp.arange(n)

    def column(j, L):
        lj = jnp.where(idx < j, L[j], 0.0)  # row j, columns < j
        d = jnp.sqrt(a[j, j] - jnp.dot(lj, lj))
        col = (a[:, j] - L @ lj) / d
        col = jnp.where(idx > j, col, 0.0).at[j].set(d)
        return L.at[:, j].set(col)

    return jax.lax.fori_loop(0, n, column, jnp.zeros_like(a))


def cholesky(a: Array) -> Array:
    """Lower Cholesky factor of a (n, n); on the CPU without LAPACK (see module)."""
    if jax.default_backend() == "cpu":
        return cholesky_loop(a)
    return jnp.linalg.cholesky(a)


def spd_solve(a: Array, b: Array) -> Array:
    """Solves a x = b for a symmetric positive definite a (n, n)."""
    return jsl.cho_solve((cholesky(a), True), b)
