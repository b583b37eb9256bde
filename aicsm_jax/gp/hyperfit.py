"""The hyper-parameter fit: projected Adam from several starts, an optional
L-BFGS polish and low-noise restarts (thesis 3.4.2, line 8).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import optax

from aicsm_jax._types import Array
from aicsm_jax.gp.model import (
    _FIELDS,
    GPConfig,
    GPParams,
    _check_data,
    _free,
    clip_params,
    default_params,
    log_marginal_likelihood,
)


def _masked(g: GPParams, free: tuple) -> GPParams:
    """The gradient of the free fields, non-finite entries dropped (0)."""
    return GPParams(
        *(
            jnp.where(jnp.isfinite(gj) & fr, gj, 0.0)
            for gj, fr in zip(g, free, strict=True)
        )
    )


def _keep_better(p, v, best_p, best_v):
    """(best_p, best_v) replaced by (p, v) where v is finite and lower."""
    better = jnp.isfinite(v) & (v < best_v)
    best_p = jax.tree.map(lambda a, b: jnp.where(better, a, b), p, best_p)
    return best_p, jnp.where(better, v, best_v)


def _starts(key: Array, cfg: GPConfig, init: GPParams, free: tuple) -> GPParams:
    """The ``cfg.n_restarts`` starts (restarts, ...): restart 0 is ``init``,
    the others move its free fields uniformly by up to ``restart_spread``."""

    def start(k: Array, i: Array) -> GPParams:
        ks = jax.random.split(k, len(_FIELDS))
        out = []
        for kj, p, fr in zip(ks, init, free, strict=True):
            u = jax.random.uniform(
                kj, p.shape, p.dtype, -cfg.restart_spread, cfg.restart_spread
            )
            out.append(jnp.where(fr & (i > 0), p + u, p))
        return clip_params(cfg, GPParams(*out))

    keys = jax.random.split(key, cfg.n_restarts)
    return jax.vmap(start)(keys, jnp.arange(cfg.n_restarts))


def _adam(cfg: GPConfig, loss, free: tuple, p0: GPParams) -> tuple[GPParams, Array]:
    """Projected Adam from p0 for ``cfg.n_steps`` steps: the best point seen
    (the last one included) and its loss."""
    schedule = optax.cosine_decay_schedule(cfg.learning_rate, cfg.n_steps, alpha=0.01)
    opt = optax.adam(schedule)
    vg = jax.value_and_grad(loss)

    def step(carry, _):
        p, s, best_p, best_v = carry
        v, g = vg(p)
        best_p, best_v = _keep_better(p, v, best_p, best_v)
        u, s = opt.update(_masked(g, free), s, p)
        p = clip_params(cfg, optax.apply_updates(p, u))
        return (p, s, best_p, best_v), None

    inf = jnp.asarray(jnp.inf, p0.log_noise.dtype)
    carry = (p0, opt.init(p0), p0, inf)
    (p, _, best_p, best_v), _ = jax.lax.scan(step, carry, None, cfg.n_steps)
    return _keep_better(p, loss(p), best_p, best_v)


def _polish(cfg: GPConfig, loss, free: tuple, p0: GPParams, v0: Array):
    """``cfg.polish_steps`` projected L-BFGS steps from p0 (loss v0): the best
    point seen and its loss."""
    lbfgs = optax.lbfgs()
    vg = jax.value_and_grad(loss)

    def step(carry, _):
        p, s, best_p, best_v = carry
        v, g = vg(p)
        g = _masked(g, free)
        u, s = lbfgs.update(g, s, p, value=v, grad=g, value_fn=loss)
        p = clip_params(cfg, optax.apply_updates(p, u))
        best_p, best_v = _keep_better(p, loss(p), best_p, best_v)
        return (p, s, best_p, best_v), None

    carry = (p0, lbfgs.init(p0), p0, v0)
    (_, _, best_p, best_v), _ = jax.lax.scan(step, carry, None, cfg.polish_steps)
    return best_p, best_v


def _best_of(cfg: GPConfig, loss, free: tuple, p0s: GPParams):
    """Adam (then L-BFGS) from every start of p0s (a batch): the best one."""
    best_ps, best_vs = jax.vmap(lambda p: _adam(cfg, loss, free, p))(p0s)
    if cfg.polish_steps > 0:
        best_ps, best_vs = jax.vmap(lambda p, v: _polish(cfg, loss, free, p, v))(
            best_ps, best_vs
        )
    vs = jnp.where(jnp.isfinite(best_vs), best_vs, jnp.inf)
    i = jnp.argmin(vs)
    return jax.tree.map(lambda a: a[i], best_ps), vs[i]


@functools.partial(jax.jit, static_argnames="cfg")
def fit(
    key: Array,
    cfg: GPConfig,
    X: Array,
    Y: Array,
    mask: Array,
    init: GPParams | None = None,
) -> GPParams:
    """Maximises the evidence over the log hyper-parameters (thesis 3.4.2, line 8).

    Projected Adam (clipped to the bounds) for ``cfg.n_steps`` steps from
    ``cfg.n_restarts`` starts, vmapped; returns the best parameters seen on
    any restart (then, with ``cfg.low_noise_restarts``, the low-noise runs
    from that point, taken only when ``cfg.low_noise_gain`` nats better).
    Non-finite evidence (a failed Cholesky) never wins and its gradient is
    dropped. Jittable and vmappable over a batch of problems.

    Args:
      key: PRNG key for the restarts.
      cfg: GP settings.
      X: (M, d) inputs; Y: (M, k) targets; mask: (M,) bool valid rows.
      init: start of restart 0 and value of the fixed fields; default
        ``default_params(cfg)``.
    """
    _check_data(cfg, X, Y, mask)
    if init is None:
        init = default_params(cfg)
    init = clip_params(cfg, GPParams(*(jnp.asarray(p, X.dtype) for p in init)))
    free = _free(cfg)

    def loss(p: GPParams) -> Array:
        return -log_marginal_likelihood(cfg, p, X, Y, mask)

    best_p, best_v = _best_of(cfg, loss, free, _starts(key, cfg, init, free))
    n_low = cfg.low_noise_restarts if free[_FIELDS.index("log_noise")] else 0
    if n_low > 0:
        frac = jnp.arange(1, n_low + 1, dtype=X.dtype) / n_low  # (n_low,)
        lo = jnp.asarray(cfg.noise_bounds[0], X.dtype)
        low_starts = jax.tree.map(
            lambda a: jnp.broadcast_to(a, (n_low, *a.shape)), best_p
        )._replace(log_noise=best_p.log_noise + frac * (lo - best_p.log_noise))
        low_p, low_v = _best_of(cfg, loss, free, clip_params(cfg, low_starts))
        take = low_v < best_v - cfg.low_noise_gain
        best_p = jax.tree.map(lambda a, b: jnp.where(take, a, b), low_p, best_p)
    return best_p
