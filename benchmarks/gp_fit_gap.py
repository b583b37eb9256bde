"""How far the learners' reward-GP fit lands below the evidence optimum.

For each reward vector (recorded ``tau<i>`` / ``y<i>`` pairs, the layout of
``scripts/record_reward_vectors.py``, or synthetic ones, ``synthetic``) it fits
the reward GP with a ``LearnerConfig``'s settings in float32 and in float64
(key ``PRNGKey(i)``, i counting vectors in the order given), evaluates each
fit's evidence in float64, and prints the gap to the optimum: the better of
scikit-learn's (``normalize_y``, 20 L-BFGS-B restarts) and the float64 fit.
With ``--time`` it also gives milliseconds per jitted fit (median of repeats).
docs/design.md (reward GP, third pass) says which vectors tune and which judge.

  python benchmarks/gp_fit_gap.py --vectors tests/data/reward_vectors.npz \\
      --synthetic 0-49 --set gp_polish_steps=20 --time
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from aicsm_jax import gp
from aicsm_jax.learners import LearnerConfig, reward_gp_config


def synthetic(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A reward-like vector (tau (K,), y (K,)), docs/design.md's generator."""
    rng = np.random.default_rng(seed)
    K = int(rng.choice([13, 15]))
    tau = np.linspace(29.0, 43.0, K)
    x = 2.0 * (tau - tau[0]) / (tau[-1] - tau[0]) - 1.0
    ell = np.exp(rng.uniform(np.log(0.05), np.log(3.0)))
    noise = np.exp(rng.uniform(np.log(1e-4), np.log(1.0)))
    cov = np.exp(-0.5 * (x[:, None] - x[None, :]) ** 2 / ell**2)
    f = np.linalg.cholesky(cov + 1e-9 * np.eye(K)) @ rng.normal(size=K)
    f = f + np.sqrt(noise) * rng.normal(size=K)
    scale = np.exp(rng.uniform(np.log(0.02), np.log(20.0)))
    return tau, rng.uniform(-20.0, 0.0) + scale * f


def _load(path: str) -> list[tuple[np.ndarray, np.ndarray]]:
    with np.load(path) as z:
        n = sum(k.startswith("y") for k in z.files)
        return [(z[f"tau{i}"], z[f"y{i}"]) for i in range(n)]


def _reference(x: np.ndarray, y: np.ndarray, jitter: float) -> float:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    kern = C(1.0, (1e-5, 1e5)) * RBF(1.0, (1e-5, 1e5)) + WhiteKernel(1e-2, (1e-5, 1e5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = GaussianProcessRegressor(
            kern,
            alpha=jitter,
            normalize_y=True,
            n_restarts_optimizer=20,
            random_state=0,
        ).fit(x, y)
    return float(ref.log_marginal_likelihood_value_)


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vectors", nargs="*", default=[], help="npz files of tau<i>/y<i>")
    ap.add_argument("--synthetic", default=None, help="generator seeds A-B, inclusive")
    ap.add_argument(
        "--set", nargs="*", default=[], help="LearnerConfig overrides, name=value"
    )
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="also fit float32 with the default settings (column 'default')",
    )
    ap.add_argument(
        "--keys", type=int, default=1, help="keys per vector (i, i+1000, ...)"
    )
    ap.add_argument("--time", action="store_true", help="also ms per fit")
    ap.add_argument(
        "--no-f64",
        action="store_true",
        help="skip the float64 fit (optimum: scikit-learn's)",
    )
    ap.add_argument("--json", default=None, help="write the gaps here")
    a = ap.parse_args(argv)
    data = [v for p in a.vectors for v in _load(p)]
    if a.synthetic:
        lo, _, hi = a.synthetic.partition("-")
        data += [synthetic(s) for s in range(int(lo), int(hi or lo) + 1)]
    over = dict(kv.split("=", 1) for kv in a.set)
    cfg = reward_gp_config(LearnerConfig(**{k: _value(v) for k, v in over.items()}))

    base = reward_gp_config(LearnerConfig())
    fit = jax.jit(lambda k, x, y, m: gp.fit(k, cfg, x, y, m))
    fit_base = jax.jit(lambda k, x, y, m: gp.fit(k, base, x, y, m))
    lml = jax.jit(lambda p, x, y, m: gp.log_marginal_likelihood(cfg, p, x, y, m))

    rows = []
    for i, (tau, y) in enumerate(data):
        x = (2.0 * (tau - tau.min()) / (tau.max() - tau.min()) - 1.0)[:, None]
        ref = _reference(x.astype(np.float64), y.astype(np.float64), cfg.jitter)
        m = np.ones(len(y), bool)
        f32, f64, f32_base = [], [], []
        for j in range(a.keys):
            key = jax.random.PRNGKey(i + 1000 * j)
            x32, y32 = jnp.asarray(x, jnp.float32), jnp.asarray(y[:, None], jnp.float32)
            p32 = fit(key, x32, y32, m)
            pb = fit_base(key, x32, y32, m) if a.baseline else p32
            with jax.enable_x64(True):
                X, Y = jnp.asarray(x, jnp.float64), jnp.asarray(y[:, None], jnp.float64)
                p32_64 = gp.GPParams(
                    *(jnp.asarray(np.asarray(v), jnp.float64) for v in p32)
                )
                f32.append(float(lml(p32_64, X, Y, m)))
                pb = gp.GPParams(*(jnp.asarray(np.asarray(v), jnp.float64) for v in pb))
                f32_base.append(float(lml(pb, X, Y, m)))
                if not a.no_f64:
                    f64.append(float(lml(fit(key, X, Y, m), X, Y, m)))
                else:
                    f64.append(ref)
        best = max(ref, max(f64))
        rows.append(
            {
                "i": i,
                "K": len(y),
                "sklearn": ref,
                "optimum": best,
                "gap_f32": [best - v for v in f32],
                "gap_f64": [best - v for v in f64],
                "gap_f32_default": [best - v for v in f32_base],
                "params_f32": [float(np.asarray(v)) for v in p32],
            }
        )
        g32, g64 = max(rows[-1]["gap_f32"]), max(rows[-1]["gap_f64"])
        gb = max(rows[-1]["gap_f32_default"])
        flag = "  <-- MISS" if g32 >= 0.1 else ""
        extra = f"  f32 default {gb:8.4f}" if a.baseline else ""
        print(
            f"{i:3d} K={len(y)} gap f32 {g32:8.4f}  f64 {g64:8.4f}{extra}{flag}",
            flush=True,
        )
    g32 = np.array([max(r["gap_f32"]) for r in rows])
    g64 = np.array([max(r["gap_f64"]) for r in rows])
    print(
        f"{len(rows)} vectors x {a.keys} keys: f32 misses (>= 0.1 nat) on "
        f"{int(np.sum(g32 >= 0.1))}, worst {g32.max():.4f}; f64 misses on "
        f"{int(np.sum(g64 >= 0.1))}, worst {g64.max():.4f}"
    )
    if a.baseline:
        gb = np.array([max(r["gap_f32_default"]) for r in rows])
        print(
            f"f32 with the default settings misses on {int(np.sum(gb >= 0.1))}, worst {gb.max():.4f}"
        )
    out = {"settings": over, "rows": rows}
    if a.time:
        tau, y = data[0]
        x = (2.0 * (tau - tau.min()) / (tau.max() - tau.min()) - 1.0)[:, None]
        m = np.ones(len(y), bool)
        runs = [("float32", jnp.float32, cfg), ("float64", jnp.float64, cfg)]
        if a.baseline:
            runs.insert(0, ("float32_default", jnp.float32, base))
        for name, dt, c in runs * 2:  # twice, interleaved: the CPU is shared
            with jax.enable_x64(dt == jnp.float64):
                X, Y = jnp.asarray(x, dt), jnp.asarray(y[:, None], dt)
                f = functools.partial(gp.fit, cfg=c)  # jitted, cfg static
                jax.block_until_ready(f(jax.random.PRNGKey(0), X=X, Y=Y, mask=m))
                ts = []
                for r in range(7):
                    t0 = time.perf_counter()
                    jax.block_until_ready(f(jax.random.PRNGKey(r), X=X, Y=Y, mask=m))
                    ts.append(time.perf_counter() - t0)
                out.setdefault(f"ms_per_fit_{name}", []).append(
                    1e3 * float(np.median(ts))
                )
                print(
                    f"{name}: {out[f'ms_per_fit_{name}'][-1]:.1f} ms per fit (K={len(y)})"
                )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
