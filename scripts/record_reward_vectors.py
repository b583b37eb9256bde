"""Draws reward vectors r(tau) that an active learner's reward GP was fitted to.

Algorithm 2, line 8 fits the reward GP to the latest CSM evaluation on the
task grid: eq. (44) rewards with the default learning-rate model
(``reward_lin`` in a study's ``results.npz``, shape (seeds, updates, K)),
eq. (41) rewards with the logistic one (``reward_exp``); ``--column`` picks
which. The study holds that evaluation after every update; this script draws
vectors from it
with a fixed generator, at updates after the initial ones (where the learner
fits the GP), and writes them as ``tau<i>`` / ``y<i>`` pairs, the layout
``tests/test_learners.py`` reads. The studies below are in the history (commit
b08dd8a: ``git worktree add ../aicsm-b08dd8a b08dd8a``, then run from there).

  python scripts/record_reward_vectors.py \\
      --study results-fresh2000/active-vs-random/ball_in_cup/active \\
              results-fresh2000/active-vs-random/basketball/active \\
      --per-study 20 --seeds 50-99 --from-update 6 --rng 20261218 \\
      --out tests/data/reward_vectors_confirm.npz
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from aicsm_jax.io import atomic_write


def _range(text: str) -> range:
    lo, _, hi = text.partition("-")
    try:
        lo_i, hi_i = int(lo), int(hi or lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A-B, got {text!r}") from None
    if hi_i < lo_i:
        raise argparse.ArgumentTypeError(f"empty range {text!r}")
    return range(lo_i, hi_i + 1)


def draw(
    study: Path, column: str, n: int, seeds: range, from_update: int, rng
) -> list[dict]:
    """Returns n vectors of one study, each with where it came from."""
    path = study / "results.npz"
    if not path.is_file():
        raise SystemExit(f"error: no results.npz in {study}")
    with np.load(path) as z:
        if column not in z.files:
            raise SystemExit(f"error: {study} has no {column!r}")
        r, tau = z[column], z["tau_values"]
    if tau.ndim != 1:
        raise SystemExit(f"error: {study} has a {tau.ndim}-D task grid; 1-D only")
    S, U, _ = r.shape
    if seeds.stop > S or from_update >= U:
        raise SystemExit(
            f"error: {study} has {S} seeds and {U} updates; asked for seeds "
            f"{seeds.start}-{seeds.stop - 1} from update {from_update}"
        )
    cells = [(s, u) for s in seeds for u in range(from_update, U)]
    pick = rng.choice(len(cells), size=n, replace=False)
    out = []
    for j in sorted(pick):
        s, u = cells[j]
        out.append(
            {
                "study": str(study),
                "seed_index": s,
                "update": u,
                "tau": tau.astype(np.float64),
                "y": r[s, u].astype(np.float64),
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--study",
        nargs="+",
        type=Path,
        required=True,
        help="folders holding a study's results.npz",
    )
    ap.add_argument(
        "--column",
        choices=("reward_lin", "reward_exp"),
        default="reward_lin",
        help="eq. (44) rewards (the default learners' GP) or eq. (41)",
    )
    ap.add_argument("--per-study", type=int, default=20)
    ap.add_argument(
        "--seeds",
        type=_range,
        default=_range("0-99"),
        help="seed indices to draw from, A-B inclusive",
    )
    ap.add_argument(
        "--from-update",
        type=int,
        default=6,
        help="first update index to draw from (after the initial ones)",
    )
    ap.add_argument("--rng", type=int, default=0, help="seed of the generator")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    if a.per_study < 1:
        ap.error("--per-study must be >= 1")
    rng = np.random.default_rng(a.rng)
    vectors = [
        v
        for st in a.study
        for v in draw(st, a.column, a.per_study, a.seeds, a.from_update, rng)
    ]
    arrays = {}
    for i, v in enumerate(vectors):
        arrays[f"tau{i}"], arrays[f"y{i}"] = v["tau"], v["y"]
    arrays["provenance_json"] = np.asarray(
        json.dumps(
            {
                "command": " ".join(
                    [
                        "python",
                        "scripts/record_reward_vectors.py",
                        *(argv or sys.argv[1:]),
                    ]
                ),
                "column": a.column,
                "vectors": [
                    {k: v[k] for k in ("study", "seed_index", "update")}
                    for v in vectors
                ],
            }
        )
    )
    atomic_write(a.out, lambda f: np.savez_compressed(f, **arrays))
    print(f"wrote {len(vectors)} vectors to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
