"""Learning-rate model J(t; beta_J): fit, evaluate, invert (thesis 3.4.2, 5.2).

J(t) predicts the reward after t policy updates of policy search, as recorded
while PoWER optimises the policy of the initial task tau0. Two families:

* ``exponential``, eq. (34): J(t) = -exp(-a (t - b)) + c. Eq. (45) is the c = 0
  case (rewards of eq. (44) are <= 0 and converge to 0): ``fixed_c=0.0``.
* ``logistic``, eq. (42): J(t) = d / (c + exp(-a (t - b))). Eq. (43) fixes c = 1
  and d = 0.66, the best reward PoWER reached on tau0: ``fixed_c=1.0`` with
  ``fixed_d=0.66`` or ``fixed_d="best"`` (d = best observed reward of the fit).

The fit is nonlinear least squares (Levenberg-Marquardt with a fixed number of
iterations, all inside ``jit``), the JAX counterpart of the thesis's
``scipy.optimize.curve_fit``. The rate a is fitted as log a, so a > 0 and J is
monotone; a free logistic c is fitted as log c, so c > 0 and J has no pole.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from aicsm_jax import _linalg
from aicsm_jax._types import Array

ModelKind = Literal["exponential", "logistic"]


@dataclasses.dataclass(frozen=True)
class LRConfig:
    """Static settings of the learning-rate model.

    Attributes:
      model: ``exponential`` (eqs. 34/45) or ``logistic`` (eqs. 42/43).
      fixed_c: hold c at this value instead of fitting it (eq. 45: 0.0; eq. 43:
        1.0). For the logistic model it must be > 0.
      fixed_d: logistic only: hold d at this value, or ``"best"`` for the best
        (largest) observed reward of the fit's data, as eq. (43) does.
      n_iter: Levenberg-Marquardt iterations (fixed, so the fit compiles once).
      inverse_eps: clamp of ``inverse``, a fraction of the model's span; see
        :func:`inverse`.
    """

    model: ModelKind = "exponential"
    fixed_c: float | None = None
    fixed_d: float | Literal["best"] | None = None
    n_iter: int = 100
    inverse_eps: float = 1e-6

    def __post_init__(self):
        if self.model not in ("exponential", "logistic"):
            raise ValueError(
                f"model must be 'exponential' or 'logistic', got {self.model!r}"
            )
        if self.model == "exponential" and self.fixed_d is not None:
            raise ValueError(
                f"fixed_d only applies to the logistic model, got {self.fixed_d!r}"
            )
        if (
            self.model == "logistic"
            and self.fixed_c is not None
            and not self.fixed_c > 0
        ):
            raise ValueError(f"logistic fixed_c must be > 0, got {self.fixed_c}")
        if isinstance(self.fixed_d, str) and self.fixed_d != "best":
            raise ValueError(f"fixed_d must be a float or 'best', got {self.fixed_d!r}")
        if self.n_iter < 1:
            raise ValueError(f"n_iter must be >= 1, got {self.n_iter}")
        if not 0.0 < self.inverse_eps < 0.5:
            raise ValueError(
                f"inverse_eps must lie in (0, 0.5), got {self.inverse_eps}"
            )

    @property
    def n_free(self) -> int:
        """Number of fitted parameters (need at least this many valid points)."""
        n = 3 if self.model == "exponential" else 4
        return n - (self.fixed_c is not None) - (self.fixed_d is not None)


def eq34() -> LRConfig:
    """J = -exp(-a (t - b)) + c with a, b, c fitted (eq. 34)."""
    return LRConfig("exponential")


def eq45() -> LRConfig:
    """J = -exp(-a (t - b)), c fixed at 0 (eq. 45, for rewards of eq. 44)."""
    return LRConfig("exponential", fixed_c=0.0)


def eq42(fixed_c: float | None = 1.0) -> LRConfig:
    """J = d / (c + exp(-a (t - b))) (eq. 42).

    With all four parameters free the model is not identifiable (only a, d/c
    and b - ln(c)/a are), so c is fixed at 1 by default; pass ``None`` to fit
    it anyway (the curve is then determined, the parameters are not).
    """
    return LRConfig("logistic", fixed_c=fixed_c)


def eq43(d: float | Literal["best"] = "best") -> LRConfig:
    """J = d / (1 + exp(-a (t - b))) with d fixed (eq. 43; thesis: d = 0.66)."""
    return LRConfig("logistic", fixed_c=1.0, fixed_d=d)


class LRParams(NamedTuple):
    """Parameters beta_J of J(t; beta_J); each a scalar (or (S,) batched)."""

    a: Array  # () rate, 1/policy update, > 0
    b: Array  # () time shift, policy updates
    c: Array  # () exponential: asymptote (reward units); logistic: > 0, unitless
    d: Array  # () logistic numerator (reward units); 0 and unused for exponential


def evaluate(cfg: LRConfig, params: LRParams, t: Array) -> Array:
    """Returns J(t; beta_J), same shape as t (policy updates -> reward)."""
    t = jnp.asarray(t)
    a, b, c, d = params
    if cfg.model == "exponential":
        return -jnp.exp(-a * (t - b)) + c  # eq. (34) / (45)
    return d / (c + jnp.exp(-a * (t - b)))  # eq. (42) / (43)


def inverse(cfg: LRConfig, params: LRParams, J: Array) -> Array:
    """Returns t = J^{-1}(J) (eq. 36), clamped to a finite time; shape of J.

    The clamp (eps = ``cfg.inverse_eps``) keeps the answer finite and NaN-free
    for every real input:

    * exponential: J is capped at c - eps * (c - J(0)), i.e. at most the
      fraction eps of the initial gap to the asymptote may remain. A reward at
      or above the asymptote c maps to t_max = -ln(eps) / a. Rewards below the
      asymptote have no lower limit (the model reaches any lower reward at an
      earlier, possibly negative, time).
    * logistic: J / (d / c) is clamped to [eps, 1 - eps]. A reward at or above
      the asymptote d / c maps to the upper limit, a reward at or below 0 (e.g.
      the zero rewards of eq. 41 before any success) to the lower limit,
      t = b - (ln c -+ ln((1 - eps) / eps)) / a.
    """
    J = jnp.asarray(J)
    a, b, c, d = params
    eps = cfg.inverse_eps
    a = jnp.maximum(a, jnp.finfo(jnp.result_type(a, float)).tiny)
    if cfg.model == "exponential":
        gap = c - J
        ok = gap > 0
        log_gap = jnp.where(ok, jnp.log(jnp.where(ok, gap, 1.0)), -jnp.inf)
        # ln(c - J(0)) = a b: cap the remaining gap at eps of the initial one.
        log_gap = jnp.maximum(log_gap, jnp.log(eps) + a * b)
        return b - log_gap / a  # eq. (36) for eq. (34)
    top = d / c
    top = jnp.where(top == 0, 1.0, top)
    y = jnp.clip(J / top, eps, 1.0 - eps)
    return b - (jnp.log(c) + jnp.log1p(-y) - jnp.log(y)) / a  # eq. (36) for (42)


# --------------------------------------------------------------------------- fit


def _fixed_d(cfg: LRConfig, J: Array, mask: Array) -> Array | None:
    if cfg.fixed_d is None:
        return None
    if cfg.fixed_d == "best":
        return jnp.max(jnp.where(mask, J, -jnp.inf))
    return jnp.asarray(cfg.fixed_d, J.dtype)


def _unpack(cfg: LRConfig, z: Array, d_fixed: Array | None) -> LRParams:
    """Maps the unconstrained vector z to LRParams (z = [log a, b, ...])."""
    a, b = jnp.exp(z[0]), z[1]
    i = 2
    if cfg.model == "exponential":
        if cfg.fixed_c is None:
            c, i = z[i], i + 1
        else:
            c = jnp.asarray(cfg.fixed_c, z.dtype)
        return LRParams(a, b, c, jnp.zeros((), z.dtype))
    if cfg.fixed_c is None:
        c, i = jnp.exp(z[i]), i + 1
    else:
        c = jnp.asarray(cfg.fixed_c, z.dtype)
    d = z[i] if d_fixed is None else d_fixed
    return LRParams(a, b, c, d)


def _line_fit(t: Array, y: Array, w: Array) -> tuple[Array, Array]:
    """Weighted least-squares line y = alpha + beta t; returns (alpha, beta)."""
    sw = jnp.maximum(w.sum(), 1.0)
    tm, ym = (w * t).sum() / sw, (w * y).sum() / sw
    stt = (w * (t - tm) ** 2).sum()
    beta = (w * (t - tm) * (y - ym)).sum() / jnp.where(stt > 0, stt, 1.0)
    return ym - beta * tm, beta


def _initial_guess(cfg: LRConfig, t: Array, J: Array, mask: Array, d_fixed) -> Array:
    """Data-driven start: a straight-line fit of the linearised model."""
    w = mask.astype(J.dtype)
    j_max = jnp.max(jnp.where(mask, J, -jnp.inf))
    j_min = jnp.min(jnp.where(mask, J, jnp.inf))
    span = j_max - j_min
    scale = jnp.maximum(span, 1e-3 * jnp.maximum(jnp.abs(j_max), 1.0))
    t_span = jnp.max(jnp.where(mask, t, -jnp.inf)) - jnp.min(
        jnp.where(mask, t, jnp.inf)
    )
    a_default = 1.0 / jnp.maximum(t_span, 1.0)
    if cfg.model == "exponential":
        # ln(c - J) = a b - a t
        c0 = j_max + 0.1 * scale if cfg.fixed_c is None else jnp.asarray(cfg.fixed_c)
        gap = jnp.maximum(c0 - J, 1e-3 * scale)
        alpha, beta = _line_fit(t, jnp.log(gap), w)
        a0 = jnp.where(beta < 0, -beta, a_default)
        b0 = alpha / a0
        z = [jnp.log(a0), b0] + ([c0] if cfg.fixed_c is None else [])
        return jnp.stack(z).astype(J.dtype)
    # logit(J / (d / c)) = a t + ln c - a b
    c0 = jnp.asarray(1.0 if cfg.fixed_c is None else cfg.fixed_c, J.dtype)
    d0 = c0 * (j_max + 0.05 * scale) if d_fixed is None else d_fixed
    y = jnp.clip(J * c0 / d0, 0.02, 0.98)
    alpha, beta = _line_fit(t, jnp.log(y) - jnp.log1p(-y), w)
    a0 = jnp.where(beta > 0, beta, a_default)
    b0 = (jnp.log(c0) - alpha) / a0
    z = [jnp.log(a0), b0]
    z += [jnp.log(c0)] if cfg.fixed_c is None else []
    z += [d0] if d_fixed is None else []
    return jnp.stack(z).astype(J.dtype)


def _check(t, J, mask) -> None:
    for name, x in (("t", t), ("J", J), ("mask", mask)):
        if jnp.ndim(x) != 1:
            raise ValueError(f"{name} must have shape (T,), got {jnp.shape(x)}")
    if not (jnp.shape(t) == jnp.shape(J) == jnp.shape(mask)):
        raise ValueError(
            "t, J and mask must share shape (T,), got "
            f"{jnp.shape(t)}, {jnp.shape(J)}, {jnp.shape(mask)}"
        )


@functools.partial(jax.jit, static_argnums=0)
def fit(cfg: LRConfig, t: Array, J: Array, mask: Array) -> LRParams:
    """Fits beta_J to rewards J recorded after t policy updates (line 3, Alg. 2).

    Least squares sum_i mask_i (J(t_i; beta_J) - J_i)^2 by Levenberg-Marquardt
    (Marquardt's diagonal scaling, fixed ``cfg.n_iter`` iterations), started
    from a straight-line fit of the linearised model. Jitted (cfg static);
    vmap over seeds freely. Needs at least ``cfg.n_free`` valid points.

    Args:
      cfg: model kind and fixed parameters (static).
      t: (T,) policy-update index of each reward.
      J: (T,) recorded rewards (reward units).
      mask: (T,) bool, True for valid points; the others are ignored.

    Returns:
      LRParams of scalars.
    """
    _check(t, J, mask)
    J = jnp.asarray(J)
    if not jnp.issubdtype(J.dtype, jnp.floating):
        J = J.astype(float)
    t = jnp.asarray(t, J.dtype)
    mask = jnp.asarray(mask, bool)
    w = mask.astype(J.dtype)
    J0 = jnp.where(mask, J, 0.0)  # masked entries may hold NaN or garbage
    d_fixed = _fixed_d(cfg, J0, mask)

    def residual(z):
        return w * (evaluate(cfg, _unpack(cfg, z, d_fixed), t) - J0)

    z0 = _initial_guess(cfg, t, J0, mask, d_fixed)
    return _unpack(cfg, _levenberg_marquardt(residual, z0, cfg.n_iter), d_fixed)


def _levenberg_marquardt(residual, z0: Array, n_iter: int) -> Array:
    """Minimises 0.5 |residual(z)|^2 from z0: Marquardt's diagonal scaling,
    ``n_iter`` fixed iterations (one compiled loop); returns z."""

    def cost(z):
        r = residual(z)
        r = jnp.where(jnp.isfinite(r), r, jnp.inf)
        return 0.5 * jnp.sum(r**2)

    def step(carry, _):
        z, lam, f = carry
        r = residual(z)
        jac = jax.jacfwd(residual)(z)
        h = jac.T @ jac
        g = jac.T @ r
        dh = jnp.diag(h)
        damp = lam * (dh + 1e-9 * jnp.maximum(dh.max(), 1e-30))
        dz = _linalg.spd_solve(h + jnp.diag(damp), -g)  # J^T J + damping: SPD
        z_new = z + dz
        f_new = cost(z_new)
        good = jnp.isfinite(f_new) & (f_new < f) & jnp.all(jnp.isfinite(dz))
        z = jnp.where(good, z_new, z)
        f = jnp.where(good, f_new, f)
        lam = jnp.clip(jnp.where(good, lam / 3.0, lam * 4.0), 1e-12, 1e12)
        return (z, lam, f), None

    carry = (z0, jnp.asarray(1e-3, z0.dtype), cost(z0))
    (z, _, _), _ = jax.lax.scan(step, carry, None, length=n_iter)
    return z


@functools.partial(jax.jit, static_argnums=0)
def refit_improvements(
    cfg: LRConfig,
    params: LRParams,
    before: Array,
    after: Array,
    steps: Array,
    mask: Array,
    j0: Array,
) -> LRParams:
    """Refits eq. (34)'s a and c to observed improvements (online refit of J).

    For the exponential model J(t + n) = c - (c - J(t)) exp(-a n) whatever the
    time shift b, so each pair (reward before, reward n updates later) is a
    residual in (a, c) alone, and eq. (37)'s Delta R does not depend on b.
    Least squares by the same Levenberg-Marquardt loop as :func:`fit`,
    started from ``params``; c stays fixed where ``cfg.fixed_c`` is set.
    b is then chosen so that J(0) = ``j0`` (the first fit's J(0), to which the
    clamp of :func:`inverse` refers); where c <= j0 the old b is kept.

    Args:
      cfg: an exponential model (static).
      params: the model in force (the start of the fit).
      before, after: (T,) rewards before and after ``steps`` (T,) updates.
      mask: (T,) bool, valid pairs; at least ``n_free - 1`` should be valid
        (with fewer, the fit stays near ``params``).
      j0: () the reward J(0) the model keeps.

    Returns:
      LRParams of scalars.
    """
    if cfg.model != "exponential":
        raise ValueError(
            f"the online refit needs the exponential model, got {cfg.model!r}"
        )
    _check(before, after, mask)
    if jnp.shape(steps) != jnp.shape(before):
        raise ValueError(
            f"steps must have shape {jnp.shape(before)}, got {jnp.shape(steps)}"
        )
    dtype = jnp.result_type(params.a, float)
    mask = jnp.asarray(mask, bool)
    w = mask.astype(dtype)
    x0 = jnp.where(mask, jnp.asarray(before, dtype), 0.0)
    x1 = jnp.where(mask, jnp.asarray(after, dtype), 0.0)
    n = jnp.asarray(steps, dtype)

    def unpack(z):
        c = z[1] if cfg.fixed_c is None else jnp.asarray(cfg.fixed_c, dtype)
        return jnp.exp(z[0]), c

    def residual(z):
        a, c = unpack(z)
        return w * (c - (c - x0) * jnp.exp(-a * n) - x1)

    z0 = [jnp.log(jnp.maximum(params.a, 1e-6))]
    z0 += [params.c] if cfg.fixed_c is None else []
    a, c = unpack(
        _levenberg_marquardt(residual, jnp.stack(z0).astype(dtype), cfg.n_iter)
    )
    gap = c - jnp.asarray(j0, dtype)
    b = jnp.where(gap > 0, jnp.log(jnp.where(gap > 0, gap, 1.0)) / a, params.b)
    return LRParams(a, b, c, jnp.zeros((), dtype))
