"""The GP model: settings, parameters, kernels, posterior and evidence.

See the package docstring (``aicsm_jax.gp``) for the kernels, the masking of
fixed-capacity training sets and the parameter storage.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from aicsm_jax import _linalg, _validate
from aicsm_jax._types import Array

KernelKind = Literal["rbf", "dot", "spatiotemporal"]

_FIELDS = (
    "log_amplitude",
    "log_lengthscale",
    "log_sigma0",
    "log_noise",
    "log_time_lengthscale",
)
_LOG_1E5 = math.log(1e5)

# The public functions below are jitted with the config static, so that eager
# calls run one compiled program; inside an outer jit/vmap they are inlined.
_jit = functools.partial(jax.jit, static_argnames="cfg")
_jit_pred = functools.partial(jax.jit, static_argnames=("cfg", "include_noise"))


@dataclasses.dataclass(frozen=True)
class GPConfig:
    """Static GP settings (hashable, static under jit).

    Attributes:
      kind: ``rbf``, ``dot`` or ``spatiotemporal`` (last input column is time).
      exponent: D of the dot kernel, eq. (27); 2 is GPDMP.
      noise: add a white-noise kernel (variance ``exp(log_noise)``).
      center_y: subtract the masked mean of each target column before
        regression and add it back in ``predict``, so one sample is predicted
        everywhere; the evidence is then that of the centred targets.
      scale_y: also divide the centred targets by their masked standard
        deviation (1 where it is 0) and scale predictions back, like
        scikit-learn's ``normalize_y=True``; the evidence is then that of the
        normalised targets, and the hyper-parameters are in their units (an
        amplitude of 1 is the data's variance). Needs ``center_y`` and one
        target column.
      jitter: added to the diagonal of the training covariance (scikit-learn's
        ``alpha``); not part of the predictive variance.
      init_lengthscale, init_noise: where ``fit`` starts (its restart 0, and
        the centre of the others) when it is given no ``init``: the
        lengthscale in input units, the white-noise variance in target units
        (normalised ones with ``scale_y``). The amplitude starts at 1.
      n_steps: Adam steps per restart in ``fit``.
      n_restarts: restarts in ``fit``; restart 0 starts at ``init``.
      learning_rate: Adam's initial step (log units), cosine-decayed to 1 %.
      restart_spread: restarts 1.. start at ``init + U(-s, s)`` (log units).
      polish_steps: L-BFGS steps (optax, zoom line search, clipped to the
        bounds) from each restart's best Adam point; 0 (the default) for none.
        Off in the learners: with it their EISP turned NaN after a few blocks
        on the toy task (cause not found yet), although the fit alone reached
        scikit-learn's optimum within 0.1 nats on 20 recorded reward vectors.
      low_noise_restarts: n extra runs (Adam, and the polish if on) after
        the ``n_restarts`` ones, each from their best point with the
        log-noise lowered to ``j / n`` of the way to its lower bound, j = 1..n
        (the last starts at the bound). Their best replaces the ordinary best
        only when its evidence is higher by more than ``low_noise_gain`` nats,
        so a fit the ordinary restarts already got right keeps its exact
        parameters. They reach an optimum at (or near) the noise bound, a
        mode of the evidence behind a dip that restarts spread around a
        larger noise miss (docs/design.md, reward GP). Ignored when the noise
        is fixed or absent; 0 (the default) for none.
      low_noise_gain: see ``low_noise_restarts`` (nats, >= 0).
      fixed: names of ``GPParams`` fields that ``fit`` leaves at ``init``.
      *_bounds: (low, high) bounds of each log-parameter, as scikit-learn's
        default (1e-5, 1e5) in natural units.
    """

    kind: KernelKind = "rbf"
    exponent: int = 2
    noise: bool = True
    center_y: bool = False
    scale_y: bool = False
    jitter: float = 1e-6
    init_lengthscale: float = 1.0
    init_noise: float = 1e-2
    n_steps: int = 300
    n_restarts: int = 4
    learning_rate: float = 0.1
    restart_spread: float = 2.0
    polish_steps: int = 0
    low_noise_restarts: int = 0
    low_noise_gain: float = 0.01
    fixed: tuple[str, ...] = ()
    amplitude_bounds: tuple[float, float] = (-_LOG_1E5, _LOG_1E5)
    lengthscale_bounds: tuple[float, float] = (-_LOG_1E5, _LOG_1E5)
    sigma0_bounds: tuple[float, float] = (-_LOG_1E5, _LOG_1E5)
    noise_bounds: tuple[float, float] = (-_LOG_1E5, _LOG_1E5)
    time_lengthscale_bounds: tuple[float, float] = (-_LOG_1E5, _LOG_1E5)

    def __post_init__(self):
        if self.kind not in ("rbf", "dot", "spatiotemporal"):
            raise ValueError(
                f"kind must be 'rbf', 'dot' or 'spatiotemporal', got {self.kind!r}"
            )
        if not isinstance(self.exponent, int) or self.exponent < 1:
            raise ValueError(f"exponent must be an int >= 1, got {self.exponent!r}")
        _validate.at_least("polish_steps", self.polish_steps, 0)
        _validate.at_least(
            ("low_noise_restarts", "low_noise_gain"),
            (self.low_noise_restarts, self.low_noise_gain),
            0,
        )
        _validate.at_least(
            ("init_lengthscale", "init_noise"),
            (self.init_lengthscale, self.init_noise),
            0,
            strict=True,
        )
        _validate.at_least(
            ("n_steps", "n_restarts"), (self.n_steps, self.n_restarts), 1
        )
        if self.scale_y and not self.center_y:
            raise ValueError("scale_y needs center_y=True")
        bad = [f for f in self.fixed if f not in _FIELDS]
        if bad:
            raise ValueError(f"fixed must name fields of {_FIELDS}, got {bad}")
        for name in (
            "amplitude",
            "lengthscale",
            "sigma0",
            "noise",
            "time_lengthscale",
        ):
            lo, hi = getattr(self, name + "_bounds")
            _validate.require(lo <= hi, f"{name}_bounds", (lo, hi), "have low <= high")


class GPParams(NamedTuple):
    """Log hyper-parameters; fields a kernel kind does not use are ignored.

    ``log_lengthscale`` may be () (isotropic) or (d,) / (d - 1,) for the
    spatiotemporal kind (one lengthscale per input column, ARD).
    """

    log_amplitude: Array  # () log variance of the signal
    log_lengthscale: Array  # () or (d,) log RBF lengthscale, input units
    log_sigma0: Array  # () log sigma_0 of the dot kernel, eqs. (26)-(27)
    log_noise: Array  # () log white-noise variance, target units^2
    log_time_lengthscale: Array  # () log lengthscale over time (spatiotemporal)


class GPPosterior(NamedTuple):
    """What ``predict`` needs: the factorised training covariance, eqs. (29)-(30)."""

    params: GPParams
    X: Array  # (M, d) training inputs (padded rows arbitrary)
    mask: Array  # (M,) bool, valid rows
    chol: Array  # (M, M) lower Cholesky factor of the masked training covariance
    alpha: Array  # (M, k) K^-1 (Y - y_mean), zero on padded rows
    y_mean: Array  # (k,) subtracted target mean (zeros unless center_y)
    y_scale: Array  # (k,) divisor of the centred targets (ones unless scale_y)


def default_params(
    cfg: GPConfig,
    amplitude: float = 1.0,
    lengthscale: float | None = None,
    sigma0: float = 1.0,
    noise: float | None = None,
    time_lengthscale: float = 1.0,
) -> GPParams:
    """Returns ``GPParams`` from natural-unit values (variances and scales).

    ``lengthscale`` and ``noise`` default to ``cfg.init_lengthscale`` and
    ``cfg.init_noise``.
    """
    lengthscale = cfg.init_lengthscale if lengthscale is None else lengthscale
    noise = cfg.init_noise if noise is None else noise

    def f(v: float) -> Array:
        return jnp.log(jnp.asarray(v, dtype=float))

    return GPParams(
        f(amplitude), f(lengthscale), f(sigma0), f(noise), f(time_lengthscale)
    )


def _free(cfg: GPConfig) -> tuple[bool, ...]:
    """Which ``GPParams`` fields the kernel uses and ``fit`` may change."""
    used = {
        "log_amplitude": True,
        "log_lengthscale": cfg.kind in ("rbf", "spatiotemporal"),
        "log_sigma0": cfg.kind == "dot",
        "log_noise": cfg.noise,
        "log_time_lengthscale": cfg.kind == "spatiotemporal",
    }
    return tuple(used[f] and f not in cfg.fixed for f in _FIELDS)


def clip_params(cfg: GPConfig, params: GPParams) -> GPParams:
    """Clips every log-parameter to its bounds in ``cfg``."""
    bounds = (
        cfg.amplitude_bounds,
        cfg.lengthscale_bounds,
        cfg.sigma0_bounds,
        cfg.noise_bounds,
        cfg.time_lengthscale_bounds,
    )
    return GPParams(
        *(jnp.clip(p, lo, hi) for p, (lo, hi) in zip(params, bounds, strict=True))
    )


def kernel(cfg: GPConfig, params: GPParams, x1: Array, x2: Array) -> Array:
    """Returns k(x1, x2) (), noise-free, for inputs x1, x2 of shape (d,)."""
    amp = jnp.exp(params.log_amplitude)
    if cfg.kind == "rbf":
        r2 = jnp.sum(((x1 - x2) / jnp.exp(params.log_lengthscale)) ** 2)
        return amp * jnp.exp(-0.5 * r2)  # eq. (25)
    if cfg.kind == "dot":
        s0sq = jnp.exp(2.0 * params.log_sigma0)
        return amp * (s0sq + jnp.dot(x1, x2)) ** cfg.exponent  # eqs. (26)-(27)
    # Spatiotemporal (da Silva et al. 2014): task RBF times time RBF.
    r2 = jnp.sum(((x1[:-1] - x2[:-1]) / jnp.exp(params.log_lengthscale)) ** 2)
    t2 = ((x1[-1] - x2[-1]) / jnp.exp(params.log_time_lengthscale)) ** 2
    return amp * jnp.exp(-0.5 * (r2 + t2))


def gram(cfg: GPConfig, params: GPParams, X1: Array, X2: Array) -> Array:
    """Returns the (n, m) cross-covariance k(X1, X2), without white noise."""
    row = jax.vmap(kernel, in_axes=(None, None, None, 0))
    return jax.vmap(row, in_axes=(None, None, 0, None))(cfg, params, X1, X2)


def _check_data(cfg: GPConfig, X: Array, Y: Array, mask: Array) -> None:
    """Static shape checks; valid under jit and vmap (shapes are static)."""
    if X.ndim != 2:
        raise ValueError(f"X must have shape (M, d), got {X.shape}")
    if Y.ndim != 2 or Y.shape[0] != X.shape[0]:
        raise ValueError(f"Y must have shape ({X.shape[0]}, k), got {Y.shape}")
    if mask.shape != (X.shape[0],):
        raise ValueError(f"mask must have shape ({X.shape[0]},), got {mask.shape}")
    if cfg.scale_y and Y.shape[1] != 1:
        raise ValueError(f"scale_y needs one target column, got Y of shape {Y.shape}")
    if cfg.kind == "spatiotemporal" and X.shape[1] < 2:
        raise ValueError(
            "spatiotemporal inputs need [task..., time] columns (d >= 2), "
            f"got d={X.shape[1]}"
        )


def _clean(X: Array, mask: Array) -> Array:
    """Zeroes padded rows so that NaN or inf there cannot leak (not even in grads)."""
    return jnp.where(mask[:, None], X, 0.0)


def _masked_cov(cfg: GPConfig, params: GPParams, X: Array, mask: Array) -> Array:
    """(M, M) training covariance with padded rows replaced by identity rows."""
    m = mask.astype(X.dtype)
    X = _clean(X, mask)
    diag = cfg.jitter + (jnp.exp(params.log_noise) if cfg.noise else 0.0)
    K = gram(cfg, params, X, X) * (m[:, None] * m[None, :])
    return K + jnp.diag(diag * m + (1.0 - m))


def _centre(cfg: GPConfig, Y: Array, mask: Array) -> tuple[Array, Array, Array]:
    """Returns (masked, normalised targets (M, k), their mean (k,), divisor (k,))."""
    m = mask.astype(Y.dtype)[:, None]
    Y = _clean(Y, mask)
    n = jnp.maximum(jnp.sum(m), 1.0)
    if cfg.center_y:
        y_mean = jnp.sum(Y * m, axis=0) / n
    else:
        y_mean = jnp.zeros(Y.shape[1], Y.dtype)
    if cfg.scale_y:  # population std, as numpy's and scikit-learn's
        var = jnp.sum(((Y - y_mean) * m) ** 2, axis=0) / n
        y_scale = jnp.where(var > 0, jnp.sqrt(jnp.where(var > 0, var, 1.0)), 1.0)
    else:
        y_scale = jnp.ones(Y.shape[1], Y.dtype)
    return (Y - y_mean) / y_scale * m, y_mean, y_scale


@_jit
def posterior(
    cfg: GPConfig, params: GPParams, X: Array, Y: Array, mask: Array
) -> GPPosterior:
    """Factorises the training covariance for eqs. (29)-(30).

    Args:
      cfg: GP settings.
      params: log hyper-parameters.
      X: (M, d) training inputs.
      Y: (M, k) training targets.
      mask: (M,) bool, rows that belong to the training set.
    """
    _check_data(cfg, X, Y, mask)
    Yc, y_mean, y_scale = _centre(cfg, Y, mask)
    L = _linalg.cholesky(_masked_cov(cfg, params, X, mask))
    alpha = jsl.cho_solve((L, True), Yc)
    return GPPosterior(params, _clean(X, mask), mask, L, alpha, y_mean, y_scale)


@_jit_pred
def predict(
    cfg: GPConfig, post: GPPosterior, x: Array, include_noise: bool = False
) -> tuple[Array, Array]:
    """Returns the predictive mean (k,) and variance () at one input x (d,).

    The variance is that of the latent f (eq. 30). With ``include_noise`` the
    white-noise variance is added, which is what scikit-learn's ``predict``
    returns when a ``WhiteKernel`` is part of its kernel. The jitter never is.
    """
    if x.shape != post.X.shape[1:]:
        raise ValueError(f"x must have shape {post.X.shape[1:]}, got {x.shape}")
    params = post.params
    k_star = jax.vmap(kernel, in_axes=(None, None, None, 0))(cfg, params, x, post.X)
    k_star = k_star * post.mask.astype(k_star.dtype)
    mean = (k_star @ post.alpha) * post.y_scale + post.y_mean  # eq. (29)
    v = jsl.solve_triangular(post.chol, k_star, lower=True)
    var = jnp.maximum(kernel(cfg, params, x, x) - jnp.dot(v, v), 0.0)  # eq. (30)
    if include_noise and cfg.noise:
        var = var + jnp.exp(params.log_noise)
    if cfg.scale_y:
        var = var * post.y_scale[0] ** 2
    return mean, var


@_jit_pred
def predict_batch(
    cfg: GPConfig, post: GPPosterior, Xs: Array, include_noise: bool = False
) -> tuple[Array, Array]:
    """``predict`` vmapped over inputs Xs (n, d): mean (n, k), variance (n,)."""
    return jax.vmap(predict, in_axes=(None, None, 0, None))(
        cfg, post, Xs, include_noise
    )


@_jit
def log_marginal_likelihood(
    cfg: GPConfig, params: GPParams, X: Array, Y: Array, mask: Array
) -> Array:
    """Returns the log evidence () of the valid rows, summed over the k outputs.

    ``-0.5 y^T K^-1 y - 0.5 log|K| - n/2 log(2 pi)`` per output (Rasmussen and
    Williams eq. 2.30), with ``n`` the number of valid rows.
    """
    _check_data(cfg, X, Y, mask)
    Yc, _, _ = _centre(cfg, Y, mask)
    L = _linalg.cholesky(_masked_cov(cfg, params, X, mask))
    alpha = jsl.cho_solve((L, True), Yc)
    n = jnp.sum(mask.astype(Y.dtype))
    k = Y.shape[1]
    return (
        -0.5 * jnp.sum(Yc * alpha)
        - k * jnp.sum(jnp.log(jnp.diagonal(L)))
        - 0.5 * k * n * jnp.log(2.0 * jnp.pi)
    )
