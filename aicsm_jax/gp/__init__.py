"""Gaussian process regression: kernels, posterior, evidence, hyper-parameter fit.

Thesis section 3.3, eqs. (25)-(30). Pure JAX; every function is written for one
problem and vmaps over a batch of independent problems (``jax.vmap(fit)``).

Kernels (``GPConfig.kind``), all scaled by an amplitude ``amp`` (a variance):
  * ``rbf``: ``amp * exp(-0.5 |x - x'|^2 / l^2)``, eq. (25).
  * ``dot``: ``amp * (sigma0^2 + x . x')^D``, eqs. (26)-(27); ``D = 2`` is GPDMP.
  * ``spatiotemporal`` (da Silva et al. 2014): inputs are ``[task..., time]``;
    ``amp * exp(-0.5 |s - s'|^2 / l^2) * exp(-0.5 (t - t')^2 / l_t^2)``.
With ``noise=True`` a white-noise kernel ``noise * I`` is added to the training
covariance, like scikit-learn's ``WhiteKernel``: it acts on the training
diagonal only, never on a cross-covariance. ``GPConfig.jitter`` (scikit-learn's
``alpha``) is added to the training diagonal for numerical stability.

Fixed-capacity training sets: ``X (M, d)``, ``Y (M, k)`` and a boolean
``mask (M,)``. Masked-out rows are removed exactly by the substitution
``K <- K * m m^T + diag(1 - m)``, ``y <- y * m``, ``k(x, X) <- k(x, X) * m``:
after a permutation the training covariance is ``blockdiag(K_valid, I)``, so
its Cholesky factor is ``blockdiag(L_valid, I)``, the padded rows of ``alpha``
are 0, they add ``log 1 = 0`` to the log-determinant, and ``n`` in the
``n/2 log 2 pi`` term counts valid rows only. The answer equals the GP fitted
on the valid rows alone. Padded rows may hold anything, NaN included: they are
zeroed with ``jnp.where`` first, so neither values nor gradients see them.

Multi-output ``Y (M, k)`` shares one kernel; the evidence is summed over the
outputs, as in scikit-learn.

Parameters are stored as logarithms (``GPParams``): amplitude and noise are
variances (scikit-learn ``ConstantKernel.constant_value``,
``WhiteKernel.noise_level``); lengthscales and ``sigma0`` are scales
(``RBF.length_scale``, ``DotProduct.sigma_0``).

The code: ``gp.model`` (settings, parameters, kernels, posterior, evidence)
and ``gp.hyperfit`` (the evidence maximisation); every name is re-exported
here, so ``from aicsm_jax import gp; gp.fit(...)`` is the way to use them.
"""

from aicsm_jax.gp.hyperfit import fit
from aicsm_jax.gp.model import (
    GPConfig,
    GPParams,
    GPPosterior,
    KernelKind,
    clip_params,
    default_params,
    gram,
    kernel,
    log_marginal_likelihood,
    posterior,
    predict,
    predict_batch,
)

__all__ = [
    "GPConfig",
    "GPParams",
    "GPPosterior",
    "KernelKind",
    "clip_params",
    "default_params",
    "fit",
    "gram",
    "kernel",
    "log_marginal_likelihood",
    "posterior",
    "predict",
    "predict_batch",
]
