"""EISP sweeps: the thesis's learning-rate EISP and da Silva et al.'s (2014) EISP.

Both score every candidate task parameter of a grid at once and return (K,)
expected improvements in skill performance; :func:`select` picks the best
(eq. 4 / eq. 40).

* :func:`eisp_learning_rate` (thesis 3.4.2, eqs. 36-39): the learning-rate model
  J(t; beta_J) predicts how much Delta more policy updates on tau_c raise its
  reward; the gain spreads to nearby tasks with weight exp(c_d |tau - tau_c|^2).
* :func:`eisp_dasilva` (thesis 2.3, eqs. 1-4): fantasise that practising tau_c
  yields the upper end of the reward GP's 95 % interval, add that point to the
  GP's data and average the change of the posterior mean over the task grid.

Task parameters are in the task's own units (cm for both thesis tasks); c_d is
in 1 / unit^2, so c_d = -0.1 assumes cm. A task parameter may be a vector
(k >= 1): the grid is (K, k), |tau - tau_c|^2 is the squared Euclidean distance
in task units, and c_d may instead give one constant per dimension (for
dimensions in different units, or to scale each by its grid spacing);
docs/thesis_ambiguities.md, "Task parameters in several dimensions".
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import gp
from aicsm_jax import learning_rate as lr
from aicsm_jax._types import Array

Variant = Literal["as_written", "candidate"]

# eq. (3): upper end of the two-sided 95 % interval of a normal distribution.
Z95 = 1.96


@dataclasses.dataclass(frozen=True)
class EISPConfig:
    """Settings of the learning-rate EISP (thesis 3.4.2, 5.4).

    Attributes:
      delta: Delta, policy updates run on the selected task (5.4: 2).
      c_d: similarity constant of eq. (38), 1 / (task unit)^2 (thesis: -0.1 in
        cm). Must be <= 0 so the gain decays with distance. A float weighs
        the squared Euclidean distance; a tuple of k floats weighs each
        dimension of a k-dimensional tau by its own constant,
        ``exp(sum_j c_d[j] (tau_j - tau_c,j)^2)``.
      variant: which improvement eq. (38) spreads. ``as_written`` (the
        default): Delta R(tau), each task's own improvement, as eq. (38) is
        printed; it reproduces the thesis's 5.4 on both tasks. ``candidate``:
        Delta R(tau_c), the candidate's own predicted improvement, as the text
        around eq. (38) and line 10 of Algorithm 2 can be read (the default
        until 2026-12-13; it sends practice to the worst task and fails on
        ball-in-a-cup). See docs/thesis_ambiguities.md.
      nonnegative: clip Delta R at 0. J is increasing, so Delta more updates
        never lower the predicted reward; a reward above the fitted asymptote
        would otherwise give a negative eq. (37).
    """

    delta: float = 2.0
    c_d: float | tuple[float, ...] = -0.1
    variant: Variant = "as_written"
    nonnegative: bool = True

    def __post_init__(self):
        if self.variant not in ("as_written", "candidate"):
            raise ValueError(
                f"variant must be 'as_written' or 'candidate', got {self.variant!r}"
            )
        if not self.delta > 0:
            raise ValueError(f"delta must be > 0 policy updates, got {self.delta}")
        if isinstance(self.c_d, (tuple, list, np.ndarray)):
            c = tuple(float(v) for v in np.asarray(self.c_d, float).reshape(-1))
            if len(c) < 1 or np.ndim(self.c_d) != 1:
                raise ValueError(f"c_d must be a float or 1-D, got {self.c_d}")
            object.__setattr__(self, "c_d", c)
        if not np.all(np.asarray(self.c_d) <= 0):
            raise ValueError(
                f"c_d must be <= 0 (gain decays with distance), got {self.c_d}"
            )


def _as_grid(name: str, x) -> Array:
    """(K,) or (K, d) -> (K, d)."""
    x = jnp.asarray(x)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"{name} must have shape (K, d) or (K,), got {x.shape}")
    return x


def _concrete(x) -> np.ndarray | None:
    """The value of x if known before tracing, else None."""
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def predicted_improvement(
    cfg: EISPConfig, lr_cfg: lr.LRConfig, lr_params: lr.LRParams, r: Array
) -> Array:
    """Returns Delta R of eq. (37) for rewards r (any shape; reward units).

    t = J^-1(r) (eq. 36; clamped, see ``learning_rate.inverse``), then
    Delta R = J(t + Delta) - r (eq. 37).
    """
    t = lr.inverse(lr_cfg, lr_params, r)  # eq. (36)
    dr = lr.evaluate(lr_cfg, lr_params, t + cfg.delta) - r  # eq. (37)
    return jnp.maximum(dr, 0.0) if cfg.nonnegative else dr


def eisp_learning_rate(
    cfg: EISPConfig,
    lr_cfg: lr.LRConfig,
    lr_params: lr.LRParams,
    taus: Array,
    r_model: Array,
    tau_low,
    tau_high,
) -> Array:
    """Returns EISP(tau_c) (K,) of eq. (39) for every candidate tau_c in taus.

    The candidates are also the grid the skill performance is summed over
    (Algorithm 2, lines 9-12: tau_c in tau_eval, eq. 39 sums over tau).

    Args:
      cfg: Delta, c_d and the eq. (38) variant.
      lr_cfg, lr_params: the learning-rate model J(t; beta_J).
      taus: (K, d) or (K,) task grid tau_eval, task units (cm).
      r_model: (K,) reward model R(tau; beta_R) on the grid (reward units).
      tau_low, tau_high: () or (d,) range of tau; eq. (39) divides by
        tau_max - tau_min (the product over dimensions for d > 1).

    Returns:
      (K,) EISP, reward units per task unit^d.
    """
    taus = _as_grid("taus", taus)
    r_model = jnp.asarray(r_model)
    if r_model.shape != taus.shape[:1]:
        raise ValueError(
            f"r_model must have shape ({taus.shape[0]},), got {r_model.shape}"
        )
    lo = jnp.broadcast_to(jnp.asarray(tau_low, taus.dtype), taus.shape[1:])
    hi = jnp.broadcast_to(jnp.asarray(tau_high, taus.dtype), taus.shape[1:])
    lo_np, hi_np = _concrete(lo), _concrete(hi)
    if lo_np is not None and hi_np is not None and not np.all(hi_np > lo_np):
        raise ValueError(f"need tau_high > tau_low, got {hi_np} and {lo_np}")
    volume = jnp.prod(hi - lo)
    per_dim = isinstance(cfg.c_d, tuple)
    if per_dim and len(cfg.c_d) != taus.shape[1]:
        raise ValueError(
            f"c_d has {len(cfg.c_d)} entries but tau has {taus.shape[1]} dimensions"
        )

    dr = predicted_improvement(cfg, lr_cfg, lr_params, r_model)  # (K,) Delta R(tau)

    def one(tau_c: Array, dr_c: Array) -> Array:
        w = distance_weight(cfg.c_d, taus, tau_c)  # (K,)
        # eq. (38): r(tau; S_{t+1}) - R(tau) = Delta R(.) exp(c_d |tau - tau_c|^2)
        gain = (dr if cfg.variant == "as_written" else dr_c) * w
        return jnp.sum(gain) / volume  # eq. (39)

    return jax.vmap(one)(taus, dr)


def distance_weight(c_d, taus: Array, tau_c: Array, xp=jnp) -> Array:
    """Returns eq. (38)'s weight exp(c_d |tau - tau_c|^2) (K,) of each grid point.

    The one place the similarity of two tasks is written: the learner's EISP
    and the reward-model experiment's figures both call it (``xp=np`` for the
    experiment's float64 numpy arrays, so its numbers stay those it recorded).

    Args:
      c_d: a float (one constant, eq. 38) or a tuple (one per dimension:
        exp(sum_j c_d[j] (tau_j - tau_c,j)^2)).
      taus: (K, d) grid; tau_c: (d,) candidate, both task units.
      xp: the array library of ``taus`` (``jax.numpy`` or ``numpy``).
    """
    sq = (taus - tau_c) ** 2
    if isinstance(c_d, tuple):
        return xp.exp(xp.sum(xp.asarray(c_d, taus.dtype) * sq, axis=-1))
    return xp.exp(c_d * xp.sum(sq, axis=-1))


def predicted_rewards(
    cfg: EISPConfig,
    lr_cfg: lr.LRConfig,
    lr_params: lr.LRParams,
    taus: Array,
    r_model: Array,
    idx: Array,
) -> Array:
    """Returns eq. (38)'s r(tau; S_{t+1}) (K,) after practising candidate ``idx``.

    Args:
      taus: (K, d) or (K,) task grid; r_model: (K,) R(tau) on it; idx: () int.
    """
    taus = _as_grid("taus", taus)
    dr = predicted_improvement(cfg, lr_cfg, lr_params, r_model)  # (K,)
    w = distance_weight(cfg.c_d, taus, taus[idx])
    gain = dr if cfg.variant == "as_written" else dr[idx]
    return r_model + gain * w


def exploration_bonus(eisp: Array, counts: Array, bonus: float) -> Array:
    """Returns EISP (K,) plus a bonus for rarely practised candidates.

    ``eisp + bonus * max(eisp) / sqrt(1 + counts)``: scaled by the best EISP
    so that it has EISP's units and no scale of its own (docs/design.md,
    "Beyond the thesis"). ``counts`` (K,) is how often each candidate's region
    was practised.
    """
    eisp = jnp.asarray(eisp)
    top = jnp.maximum(jnp.max(eisp), 0.0)
    return eisp + bonus * top / jnp.sqrt(1.0 + jnp.asarray(counts, eisp.dtype))


def exclude(scores: Array, allowed: Array) -> Array:
    """Returns scores (K,) with -inf where not ``allowed`` (K,) bool; where no
    candidate is allowed, the scores unchanged (a pick must remain)."""
    allowed = jnp.asarray(allowed, bool)
    keep = allowed | ~jnp.any(allowed)
    return jnp.where(keep, scores, -jnp.inf)


def select_batch(
    cfg: EISPConfig,
    lr_cfg: lr.LRConfig,
    lr_params: lr.LRParams,
    taus: Array,
    r_model: Array,
    tau_low,
    tau_high,
    n: int,
    adjust=None,
) -> tuple[Array, Array]:
    """Greedy batch of ``n`` EISP picks (parallel practice of n tasks).

    The first pick is eq. (40)'s; before each further pick R(tau) is replaced
    by eq. (38)'s prediction r(tau; S_{t+1}) for the picks so far and the EISP
    is computed again, the picks made excluded.

    Args:
      n: picks (static), at most K.
      adjust: optional ``(eisp (K,)) -> scores (K,)`` applied before each
        argmax (an exploration bonus, an exclusion).

    Returns:
      (picks (n,) int, EISP (K,) of the first pick's round).
    """
    taus = _as_grid("taus", taus)
    K = taus.shape[0]
    if not 1 <= n <= K:
        raise ValueError(f"n must lie in [1, {K}] picks, got {n}")
    r = jnp.asarray(r_model)
    taken = jnp.zeros(K, bool)
    picks, first = [], None
    for _ in range(n):
        eisp = eisp_learning_rate(cfg, lr_cfg, lr_params, taus, r, tau_low, tau_high)
        first = eisp if first is None else first
        score = eisp if adjust is None else adjust(eisp)
        idx = select(jnp.where(taken, -jnp.inf, score))
        picks.append(idx)
        taken = taken.at[idx].set(True)
        r = predicted_rewards(cfg, lr_cfg, lr_params, taus, r, idx)
    return jnp.stack(picks), first


def select(eisp: Array) -> Array:
    """Returns the index () of the best candidate, eq. (4)/(40); ties: the first."""
    eisp = jnp.asarray(eisp)
    if eisp.ndim != 1:
        raise ValueError(f"eisp must have shape (K,), got {eisp.shape}")
    return jnp.argmax(eisp)


def _with_time(x: Array, t: Array) -> Array:
    """Appends the time column: (n, d) -> (n, d + 1)."""
    col = jnp.broadcast_to(jnp.asarray(t, x.dtype), x.shape[:-1] + (1,))
    return jnp.concatenate([x, col], axis=-1)


@functools.partial(jax.jit, static_argnums=0)
def eisp_dasilva(
    gp_cfg: gp.GPConfig,
    gp_params: gp.GPParams,
    X: Array,
    y: Array,
    mask: Array,
    candidates: Array,
    eval_taus: Array,
    t_now=0.0,
) -> Array:
    """Returns da Silva et al.'s EISP_t(tau_c) (K,), eq. (2), for every candidate.

    For each candidate: j = mu_t(tau_c) + 1.96 sigma_t(tau_c) (eq. 3, sigma the
    latent posterior std, no observation noise); the data become
    D_t + {(tau_c, j)}, appended as one extra row (the caller's fixed-capacity
    set is left untouched, so it needs no free slot); EISP is the mean over
    eval_taus of mu_{t+1} - mu_t, i.e. eq. (2) with uniform P(tau).

    With ``gp_cfg.kind == "spatiotemporal"`` the GP's last input column is time
    (da Silva's practice index): mu_t, sigma_t and j are evaluated at time
    t_now, the fantasy point is placed at t_now + 1 and mu_{t+1} is evaluated
    at t_now + 1. For other kernels t_now is ignored. Jitted (gp_cfg static);
    vmap over seeds freely.

    Args:
      gp_cfg, gp_params: the reward GP (hyper-parameters kept fixed).
      X: (M, d) training task parameters, or (M, d + 1) [task, time] for the
        spatiotemporal kernel.
      y: (M,) observed rewards.
      mask: (M,) bool, valid rows of X, y.
      candidates: (K, d) or (K,) candidate task parameters tau_c.
      eval_taus: (E, d) or (E,) grid the skill performance averages over.
      t_now: () current time t (spatiotemporal kernel only).

    Returns:
      (K,) EISP in reward units.
    """
    candidates = _as_grid("candidates", candidates)
    eval_taus = _as_grid("eval_taus", eval_taus)
    X, y, mask = jnp.asarray(X), jnp.asarray(y), jnp.asarray(mask, bool)
    st = gp_cfg.kind == "spatiotemporal"
    d = candidates.shape[1]
    want = d + 1 if st else d
    if X.ndim != 2 or X.shape[1] != want:
        extra = " ([task..., time])" if st else ""
        raise ValueError(f"X must have shape (M, {want}){extra}, got {X.shape}")
    if y.shape != X.shape[:1] or mask.shape != X.shape[:1]:
        raise ValueError(
            f"y and mask must have shape ({X.shape[0]},), "
            f"got {y.shape} and {mask.shape}"
        )
    if eval_taus.shape[1] != d:
        raise ValueError(f"eval_taus must have {d} columns, got {eval_taus.shape}")
    dtype = jnp.result_type(X.dtype, y.dtype, candidates.dtype, float)
    X, y = X.astype(dtype), y.astype(dtype)
    candidates, eval_taus = candidates.astype(dtype), eval_taus.astype(dtype)
    t_now = jnp.asarray(t_now, dtype)

    def inputs(x: Array, t: Array) -> Array:
        return _with_time(x, t) if st else x

    post = gp.posterior(gp_cfg, gp_params, X, y[:, None], mask)
    mu_t = gp.predict_batch(gp_cfg, post, inputs(eval_taus, t_now))[0][:, 0]  # (E,)
    x_next = inputs(eval_taus, t_now + 1.0)
    X_u = jnp.concatenate([X, jnp.zeros((1, X.shape[1]), dtype)])
    mask_u = jnp.concatenate([mask, jnp.ones((1,), bool)])

    def one(tau_c: Array) -> Array:
        mean, var = gp.predict(gp_cfg, post, inputs(tau_c, t_now))
        j = mean[0] + Z95 * jnp.sqrt(var)  # eq. (3)
        Xc = X_u.at[-1].set(inputs(tau_c, t_now + 1.0))
        yc = jnp.concatenate([y, j[None]])
        post_u = gp.posterior(gp_cfg, gp_params, Xc, yc[:, None], mask_u)
        mu_next = gp.predict_batch(gp_cfg, post_u, x_next)[0][:, 0]
        return jnp.mean(mu_next - mu_t)  # eq. (2), uniform P(tau) on the grid

    return jax.vmap(one)(candidates)
