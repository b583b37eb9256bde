"""Regenerates every experiment of the thesis's chapter 5, one subcommand each.

    python scripts/thesis_experiments.py csm-optima --task toy --scale small
    python scripts/thesis_experiments.py active-vs-random --task ball_in_cup basketball
    python scripts/thesis_experiments.py all --task ball_in_cup basketball \
        --scale budget --out runs/budget
    python scripts/thesis_experiments.py all --task ball_in_cup basketball \
        --scale full --dry-run          # the plan: rollouts, batches, time model

Subcommands (thesis section), each a module of ``aicsm_jax/experiments/``:
  csm-optima (5.1.1)       PoWER optima for 6 task parameters; CSMs GPDMP-3, RBF-3,
                           RBF-6; Figs. 11-13.                     csm_optima.py
  random-optima (5.1.2)    random task order, each task practised "to the optimum";
                           Fig. 14.                          optimum_learners.py
  dasilva (5.1.3)          da Silva et al. 2014 (spatio-temporal reward GP); Fig. 15.
  learning-rate (5.2)      PoWER from the demo on several task parameters; eq. (43)
                           and eq. (34)/(45) fits; Figs. 18-20; are the eq. (44)
                           curves translations of one another?  learning_rate.py
  reward-model (5.3)       reward GP, eq. (37) predictions and eq. (38) for the
                           next candidate after a few blocks of Algorithm 2, read
                           from an active study's history; Fig. 21. reward_model.py
  active-vs-random (5.4)   Algorithm 2 vs random task order; Figs. 22-23; bootstrap
                           intervals and a Mann-Whitney test. active_vs_random.py
  ablation                 the thesis's hand-made choices, one at a time; the
                           reference "baseline" is the learner's defaults. ablation.py
  all                      all of the above, sizes from --scale.

Every experiment writes ``OUT/<experiment>/<task>/`` (OUT: --out, by default
runs/experiments): PNG figures, then
``result.json`` (config, seeds, versions, device, command, numbers, the thesis's
numbers and the comparisons ``scripts/results_report.py`` turns into
``docs/results.md``). Files are written atomically; ``result.json`` is written
last, so its presence means the experiment finished. Rerunning a finished
experiment with the same config loads it (``--force`` recomputes); the studies
of the learners resume from their checkpoints.

Sharing: ``all`` runs csm-optima's and learning-rate's PoWER runs of the first
task as one batch, and reward-model and ablation (baseline) reuse the active
study of active-vs-random when their settings match (seed i's key does not
depend on the seed count, and the first n updates of a longer study are the
shorter one's).

Batching: every rollout of a PoWER experiment (all task parameters and seeds)
goes to the task in one ``evaluate`` call per update inside one ``lax.scan``
(``aicsm_jax.power_curves``); the task maps its worlds with the batching switch
(vmap on a GPU, ``lax.map`` on the CPU). Studies of the learners run through
``aicsm_jax.study.run_study`` (seeds batched, sharded over local devices).

The same runs: ``aicsm-jax experiment NAME ...`` with the same flags.
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import sys
from pathlib import Path

try:
    import aicsm_jax  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aicsm_jax.experiments import EXPERIMENTS, REGISTRY, command, runner

__all__ = ["EXPERIMENTS", "REGISTRY", "build_parser", "main", "runner"]


def build_parser():
    """The parser of this script (the same subcommands as ``aicsm-jax experiment``)."""
    return command.build_parser("thesis_experiments.py")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv, args.prog = argv, runner.SCRIPT
    return command.main(args)


if __name__ == "__main__":
    sys.exit(main())
