"""The learning check that admits a physics setting: same learning, other physics.

    # on the machine with the candidate physics (a GPU for MJX-Warp):
    python scripts/learning_check.py run --physics '{"impl": "warp"}' --out lc_warp
    # anywhere, against the committed MuJoCo C run of the same seeds:
    python scripts/learning_check.py compare --reference REF_STUDY --candidate lc_warp

``run`` runs the active learner on ball-in-a-cup, 32 seeds from base seed 3000,
40 updates, today's defaults, with the given physics (``scene.PHYSICS_KEYS``
as JSON, or a preset name). ``compare`` applies the criterion fixed before the
runs (docs/design.md, "MJX's two implementations"; docs/scenes.md for the
``fast`` preset): at every update, the difference of the two studies' mean
skill performance (eq. 41) and of their mean success rate lies within 1.96
standard errors of the difference (the seeds' spread in each study). The two
studies must have the same learner settings and seed keys; only the physics
may differ. It prints one line per failing update and a JSON verdict, and exits
1 where the check fails.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import sys

import numpy as np

SEED, N_SEEDS, UPDATES, CHUNK = 3000, 32, 40, 10


def within(
    a: np.ndarray, b: np.ndarray, z: float = 1.96
) -> tuple[np.ndarray, np.ndarray]:
    """Per update: |mean a - mean b| / (z SE of the difference), and whether <= 1.

    Args:
      a, b: (seeds, updates) arrays of two independent sets of runs.
    """
    se = np.sqrt(
        a.var(axis=0, ddof=1) / a.shape[0] + b.var(axis=0, ddof=1) / b.shape[0]
    )
    diff = np.abs(a.mean(axis=0) - b.mean(axis=0))
    ratio = np.where(
        se > 0, diff / (z * np.where(se > 0, se, 1.0)), np.where(diff > 0, np.inf, 0.0)
    )
    return ratio, ratio <= 1.0


def compare(reference: str, candidate: str, n_seeds: int = N_SEEDS) -> dict:
    """The criterion over the first ``n_seeds`` seeds of both studies."""
    from aicsm_jax.study import load_results

    return compare_results(load_results(reference), load_results(candidate), n_seeds)


def compare_results(ref: dict, cand: dict, n_seeds: int = N_SEEDS) -> dict:
    """``compare`` on two loaded studies (``study.load_results`` dicts)."""
    rs, cs = ref["meta"]["spec"], cand["meta"]["spec"]
    if rs["learner"] != cs["learner"]:
        diff = sorted(
            k for k in rs["learner"] if rs["learner"][k] != cs["learner"].get(k)
        )
        raise SystemExit(f"error: the studies' learner settings differ in {diff}")
    rk = np.asarray(ref["meta"]["seeds"]["keys"])[:n_seeds]
    ck = np.asarray(cand["meta"]["seeds"]["keys"])[:n_seeds]
    if rk.shape != ck.shape or not np.array_equal(rk, ck):
        raise SystemExit("error: the studies' first seeds have different keys")
    out = {
        "reference": {
            "task_kwargs": rs["task_kwargs"],
            "device": ref["meta"].get("device"),
        },
        "candidate": {
            "task_kwargs": cs["task_kwargs"],
            "device": cand["meta"].get("device"),
        },
        "seeds": n_seeds,
        "updates": int(min(ref["sp_exp"].shape[1], cand["sp_exp"].shape[1])),
    }
    u = out["updates"]
    ok_all = True
    for key in ("sp_exp", "success_rate"):
        a = np.asarray(ref[key], float)[:n_seeds, :u]
        b = np.asarray(cand[key], float)[:n_seeds, :u]
        ratio, ok = within(a, b)
        ok_all &= bool(ok.all())
        out[key] = {
            "max_ratio": float(ratio.max()),
            "failing_updates": [int(i + 1) for i in np.flatnonzero(~ok)],
            "final_reference": float(a[:, -1].mean()),
            "final_candidate": float(b[:, -1].mean()),
        }
    out["holds"] = ok_all
    return out


def run(physics: str, out: str, n_seeds: int, updates: int) -> None:
    """The candidate study (the learner's defaults, the check's seeds)."""
    from aicsm_jax.learners import LearnerConfig
    from aicsm_jax.study import StudySpec, run_study
    from aicsm_jax.tasks.scene import PHYSICS_PRESETS, check_physics

    phys = check_physics(physics if physics in PHYSICS_PRESETS else json.loads(physics))
    spec = StudySpec(
        task="ball_in_cup",
        learner=LearnerConfig(learner="active", n_updates=updates),
        n_seeds=n_seeds,
        seed=SEED,
        chunk=CHUNK,
        task_kwargs={"physics": phys} if phys else {},
        batch_mode="vmap",
    )
    run_study(spec, out, progress=lambda line: print(line, flush=True))


def _add_seeds(p: argparse.ArgumentParser) -> None:
    """The seeds compared: StudySpec's seed count, by the one generator."""
    from aicsm_jax import _flags

    _flags.add_dataclass_flags(
        p,
        "StudySpec",
        _flags.table()["study_spec"],
        _flags.STUDY_LEGACY_FLAGS,
        only=("n_seeds",),
        given={"n_seeds": (N_SEEDS, N_SEEDS)},
    )


def main(argv=None) -> int:
    from aicsm_jax import _flags

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the candidate study here")
    r.add_argument("--physics", required=True, help="preset name or JSON overrides")
    r.add_argument("--out", required=True)
    _add_seeds(r)
    _flags.add_dataclass_flags(  # the learner's --updates, by the one generator
        r,
        "LearnerConfig",
        _flags.table()["learner_config"],
        _flags.LEARNER_LEGACY_FLAGS,
        only=("n_updates",),
        given={"n_updates": (UPDATES, UPDATES)},
    )
    c = sub.add_parser("compare", help="apply the criterion")
    c.add_argument("--reference", required=True, help="a finished study folder")
    c.add_argument("--candidate", required=True, help="a finished study folder")
    _add_seeds(c)
    c.add_argument("--json", default=None, help="write the verdict here too")
    a = p.parse_args(argv)
    if a.cmd == "run":
        if a.n_seeds < 2 or a.n_updates < 1:
            p.error("--seeds must be >= 2 and --updates >= 1")
        run(a.physics, a.out, a.n_seeds, a.n_updates)
        return 0
    res = compare(a.reference, a.candidate, a.n_seeds)
    for key in ("sp_exp", "success_rate"):
        for u in res[key]["failing_updates"]:
            print(f"update {u}: {key} differs by more than 1.96 SE", file=sys.stderr)
    print(json.dumps(res, indent=2))
    if a.json:
        from aicsm_jax.io import write_json

        write_json(a.json, res)
    return 0 if res["holds"] else 1


if __name__ == "__main__":
    sys.exit(main())
