"""Contextual skill model: a GP from task parameter to policy parameters.

Thesis sections 3.4.1 and 5.1. The CSM ``S(tau)`` maps a task parameter
``tau (d,)`` to DMP weights ``theta (P,)`` by GP regression (one kernel shared by
the P outputs) on a database ``D = {(tau_i, theta_i)}`` of policies.

* Kernels: ``gpdmp`` is the dot-product kernel with exponent 2 (eq. 27,
  GPDMP, section 5.1): its posterior mean is a quadratic in ``tau``, so 3
  samples in 1-D determine it exactly. ``rbf`` is eq. (25).
* Inputs are normalised to ``[-1, 1]`` per dimension with ``tau_low`` and
  ``tau_high`` before the GP: it keeps ``(sigma0^2 + x . x')^2`` well
  conditioned (raw ``tau ~ 40 cm`` would make ``x . x'`` dominate and the Gram
  nearly singular) and makes the RBF lengthscale a fraction of the range.
* Targets are centred (``GPConfig.center_y``), so one sample gives a constant
  policy instead of one that decays to zero.
* Selection (summary, section 6): ``regions`` fits on the most recent valid
  sample of each region; ``all`` on every valid sample. Regions are the cells
  of a grid with ``n_regions`` equal-width bins per task dimension (for the
  thesis's scalar ``tau``: 3 equal-width intervals of ``[tau_low, tau_high]``).
  A ``tau`` on an inner boundary belongs to the upper bin; ``tau_high`` to the
  last.
* The database is fixed-capacity with a mask; when full, ``add`` overwrites the
  oldest sample (smallest insertion stamp).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import gp
from aicsm_jax._types import Array


@dataclasses.dataclass(frozen=True, kw_only=True)
class CSMConfig:
    """Static CSM settings (hashable, static under jit); keyword-only.

    Attributes:
      tau_low, tau_high: bounds of the task range, a float or one per task
        dimension (task units, e.g. cm); stored as tuples of floats.
      kernel: ``gpdmp`` (dot kernel, exponent 2) or ``rbf``.
      selection: ``regions`` (most recent sample per region) or ``all``.
      n_regions: equal-width bins per task dimension.
      capacity: slots of the database.
      fit_hyper: maximise the evidence over the GP's hyper-parameters in
        ``fit`` (starting at the values below); else use those values.
      gp: the GP settings; ``None`` derives them from ``kernel`` (noise on,
        targets centred).
      amplitude, lengthscale, sigma0, noise: the GP's hyper-parameters in
        natural units, on normalised inputs; ``noise`` is a variance relative
        to ``amplitude`` (for the GP mean only their ratio matters), a small
        ridge that keeps duplicate or many samples (``selection="all"``, more
        samples than the 3 quadratic features in 1-D) well posed.
    """

    tau_low: float | tuple[float, ...]
    tau_high: float | tuple[float, ...]
    kernel: Literal["gpdmp", "rbf"] = "gpdmp"
    selection: Literal["regions", "all"] = "regions"
    n_regions: int = 3
    capacity: int = 32
    fit_hyper: bool = False
    gp: gp.GPConfig | None = None
    amplitude: float = 1.0
    lengthscale: float = 0.5
    sigma0: float = 1.0
    noise: float = 1e-5

    def __post_init__(self):
        lo = tuple(float(v) for v in np.atleast_1d(np.asarray(self.tau_low, float)))
        hi = tuple(float(v) for v in np.atleast_1d(np.asarray(self.tau_high, float)))
        if (
            len(lo) != len(hi)
            or np.ndim(self.tau_low) > 1
            or np.ndim(self.tau_high) > 1
        ):
            raise ValueError(
                "tau_low and tau_high must be floats or 1-D of one length, got "
                f"{self.tau_low} and {self.tau_high}"
            )
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ValueError(f"expected tau_low < tau_high, got {lo} and {hi}")
        object.__setattr__(self, "tau_low", lo)
        object.__setattr__(self, "tau_high", hi)
        if self.kernel not in ("gpdmp", "rbf"):
            raise ValueError(f"kernel must be 'gpdmp' or 'rbf', got {self.kernel!r}")
        if self.selection not in ("regions", "all"):
            raise ValueError(
                f"selection must be 'regions' or 'all', got {self.selection!r}"
            )
        if self.n_regions < 1 or self.capacity < 1:
            raise ValueError(
                "n_regions and capacity must be >= 1, got "
                f"{self.n_regions} and {self.capacity}"
            )
        if self.gp is not None and self.gp.kind != self._kind:
            raise ValueError(
                f"gp.kind must be {self._kind!r} for kernel {self.kernel!r}, "
                f"got {self.gp.kind!r}"
            )

    @property
    def _kind(self) -> str:
        return "dot" if self.kernel == "gpdmp" else "rbf"

    @property
    def d(self) -> int:
        """Number of task dimensions."""
        return len(self.tau_low)

    @property
    def gp_config(self) -> gp.GPConfig:
        """The GP settings ``fit`` uses."""
        if self.gp is not None:
            return self.gp
        return gp.GPConfig(kind=self._kind, exponent=2, noise=True, center_y=True)

    def gp_params(self) -> gp.GPParams:
        """The hyper-parameters used (``fit_hyper=False``) or fitted from."""
        return gp.default_params(
            self.gp_config,
            amplitude=self.amplitude,
            lengthscale=self.lengthscale,
            sigma0=self.sigma0,
            noise=self.noise * self.amplitude,
        )


class Database(NamedTuple):
    """Fixed-capacity policy database ``D_t`` (section 3.4.1)."""

    taus: Array  # (C, d) task parameters, task units
    thetas: Array  # (C, P) policy parameters
    valid: Array  # (C,) bool, slot holds a sample
    stamp: Array  # (C,) int32 insertion index of the sample, -1 if empty
    count: Array  # () int32 samples added so far (next stamp)


class CSM(NamedTuple):
    """A fitted contextual skill model."""

    post: gp.GPPosterior  # posterior on normalised tau
    params: gp.GPParams  # hyper-parameters used
    mask: Array  # (C,) bool, database slots the model was fitted on


def normalise(cfg: CSMConfig, tau: Array) -> Array:
    """Maps tau (..., d) from [tau_low, tau_high] to [-1, 1] per dimension."""
    lo = jnp.asarray(cfg.tau_low, tau.dtype)
    hi = jnp.asarray(cfg.tau_high, tau.dtype)
    return 2.0 * (tau - lo) / (hi - lo) - 1.0


def _check_range(cfg: CSMConfig, taus) -> None:
    """Raises ValueError unless every concrete tau (..., d) lies in the range."""
    if isinstance(taus, jax.core.Tracer):
        return  # traced values cannot be checked; out-of-range ones extrapolate
    t = np.asarray(taus, float)
    lo, hi = np.asarray(cfg.tau_low), np.asarray(cfg.tau_high)
    eps = 1e-6 * (hi - lo)
    if not (np.all(np.isfinite(t)) and np.all(t >= lo - eps) and np.all(t <= hi + eps)):
        bad = t[~np.all((t >= lo - eps) & (t <= hi + eps), axis=-1)]
        raise ValueError(
            f"tau must lie in [{list(cfg.tau_low)}, {list(cfg.tau_high)}], got {bad}"
        )


def _check_tau(cfg: CSMConfig, tau) -> Array:
    """Returns tau as a (d,) float array; checks its shape, and its range if concrete.

    A scalar is accepted when d == 1.
    """
    tau = jnp.asarray(tau)
    if not jnp.issubdtype(tau.dtype, jnp.floating):
        tau = tau.astype(float)
    if tau.shape == () and cfg.d == 1:
        tau = tau.reshape(1)
    if tau.shape != (cfg.d,):
        raise ValueError(f"tau must have shape ({cfg.d},), got {tau.shape}")
    _check_range(cfg, tau)
    return tau


def empty_database(cfg: CSMConfig, n_params: int, dtype=jnp.float32) -> Database:
    """Returns a database with ``cfg.capacity`` empty slots for (d,) -> (n_params,)."""
    if n_params < 1:
        raise ValueError(f"n_params must be >= 1, got {n_params}")
    C = cfg.capacity
    return Database(
        taus=jnp.zeros((C, cfg.d), dtype),
        thetas=jnp.zeros((C, n_params), dtype),
        valid=jnp.zeros(C, bool),
        stamp=jnp.full(C, -1, jnp.int32),
        count=jnp.zeros((), jnp.int32),
    )


def add(
    db: Database, tau: Array, theta: Array, cfg: CSMConfig | None = None
) -> Database:
    """Returns ``db`` with (tau (d,), theta (P,)) in an empty slot, else the oldest.

    Shapes are always checked; with ``cfg`` a concrete tau is range-checked too.
    """
    d = db.taus.shape[1]
    tau = jnp.asarray(tau, db.taus.dtype)
    if tau.shape == () and d == 1:
        tau = tau.reshape(1)
    if tau.shape != (d,):
        raise ValueError(f"tau must have shape ({d},), got {tau.shape}")
    if cfg is not None:
        _check_tau(cfg, tau)
    theta = jnp.asarray(theta, db.thetas.dtype)
    if theta.shape != db.thetas.shape[1:]:
        raise ValueError(
            f"theta must have shape {db.thetas.shape[1:]}, got {theta.shape}"
        )
    return _add(db, tau, theta)


@jax.jit
def _add(db: Database, tau: Array, theta: Array) -> Database:
    # Empty slots have stamp -1, so argmin takes the first empty slot, else the oldest.
    slot = jnp.argmin(jnp.where(db.valid, db.stamp, -1))
    return Database(
        taus=db.taus.at[slot].set(tau),
        thetas=db.thetas.at[slot].set(theta),
        valid=db.valid.at[slot].set(True),
        stamp=db.stamp.at[slot].set(db.count),
        count=db.count + 1,
    )


def region_index(cfg: CSMConfig, tau: Array) -> Array:
    """Returns the grid cell () int32 of one tau (d,), in [0, n_regions**d)."""
    n = cfg.n_regions
    u = (normalise(cfg, tau) + 1.0) / 2.0  # [0, 1] per dimension
    bins = jnp.clip(jnp.floor(u * n), 0, n - 1).astype(jnp.int32)
    return jnp.sum(bins * n ** jnp.arange(cfg.d, dtype=jnp.int32))


@functools.partial(jax.jit, static_argnames="cfg")
def selection_mask(cfg: CSMConfig, db: Database) -> Array:
    """Returns the (C,) bool mask of the samples the CSM is fitted on."""
    if cfg.selection == "all":
        return db.valid
    cell = jax.vmap(region_index, in_axes=(None, 0))(cfg, db.taus)  # (C,)
    score = jnp.where(db.valid, db.stamp, -1)
    same = cell[:, None] == cell[None, :]
    newest = jnp.max(jnp.where(same, score[None, :], -1), axis=1)  # (C,)
    return db.valid & (db.stamp == newest)


@functools.partial(jax.jit, static_argnames="cfg")
def fit(key: Array, cfg: CSMConfig, db: Database) -> CSM:
    """Fits S(tau) to the selected samples of ``db`` (Algorithm 2, line 16).

    With ``cfg.fit_hyper`` the hyper-parameters maximise the evidence
    (``gp.fit``, ``key`` seeds its restarts); else ``key`` is unused. An empty
    selection gives a model that predicts zeros.
    """
    gcfg = cfg.gp_config
    mask = selection_mask(cfg, db)
    X = normalise(cfg, db.taus)
    params = cfg.gp_params()
    params = gp.GPParams(*(jnp.asarray(p, X.dtype) for p in params))
    if cfg.fit_hyper:
        params = gp.fit(key, gcfg, X, db.thetas, mask, init=params)
    post = gp.posterior(gcfg, params, X, db.thetas, mask)
    return CSM(post=post, params=params, mask=mask)


def predict(cfg: CSMConfig, csm: CSM, tau: Array) -> Array:
    """Returns theta (P,) = S(tau), the GP mean (eq. 29) at tau (d,) (or () if d = 1).

    Raises ValueError for a wrong shape, or a concrete tau outside the range.
    """
    return _predict(cfg, csm, _check_tau(cfg, tau))


@functools.partial(jax.jit, static_argnames="cfg")
def _predict(cfg: CSMConfig, csm: CSM, tau: Array) -> Array:
    mean, _ = gp.predict(
        cfg.gp_config, csm.post, normalise(cfg, tau.astype(csm.post.X.dtype))
    )
    return mean


def predict_batch(cfg: CSMConfig, csm: CSM, taus: Array) -> Array:
    """Returns thetas (n, P) at taus (n, d) (or (n,) if d = 1)."""
    taus = jnp.asarray(taus)
    if taus.ndim == 1 and cfg.d == 1:
        taus = taus[:, None]
    if taus.ndim != 2 or taus.shape[1] != cfg.d:
        raise ValueError(f"taus must have shape (n, {cfg.d}), got {taus.shape}")
    _check_range(cfg, taus)
    return _predict_batch(cfg, csm, taus)


@functools.partial(jax.jit, static_argnames="cfg")
def _predict_batch(cfg: CSMConfig, csm: CSM, taus: Array) -> Array:
    return jax.vmap(_predict, in_axes=(None, None, 0))(cfg, csm, taus)
