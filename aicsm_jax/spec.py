"""What a study runs: its spec, and the fingerprint that names it on disk.

A ``StudySpec`` is the whole of a study's settings (task, learner, seeds,
chunks); ``fingerprint`` hashes it, so that files of another study are refused
(``aicsm_jax.results``); ``spec_diff`` says how two specs differ.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from aicsm_jax import _validate
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.tasks import TASK_NAMES, protocol

FORMAT_VERSION = 1
# The CSM database of each seed, saved in results.npz: Database field -> key.
DB_KEYS = {
    "taus": "db_taus",
    "thetas": "db_thetas",
    "valid": "db_valid",
    "stamp": "db_stamp",
}
SEED_LIMIT = 2**32  # jax.random.PRNGKey keeps 32 bits of a seed
# Learner fields added after studies were first written, at the value that
# does what the studies before them did. A spec at these values is written,
# compared and fingerprinted without them (``canonical``), so a folder
# written before a field existed still loads and resumes, and reads back as
# what it ran (``from_json`` fills a missing field with its value here, which
# for the reward-GP fit's start and step is not today's default).
ADDED_FIELDS = {
    "power_reuse": True,
    "policy_search": "power",
    "gp_learning_rate": 0.1,
    "gp_init_lengthscale": 1.0,
    "gp_init_noise": 1e-2,
    # options beyond the thesis (docs/design.md), off in every earlier study
    "explore_bonus": 0.0,
    "max_region_streak": 0,
    "lr_refit": False,
    "n_parallel": 1,
    "gp_low_noise_restarts": 0,
}


@dataclass(frozen=True)
class StudySpec:
    """What a study runs.

    Attributes:
      task: a built-in task name (``ball_in_cup``, ``basketball``, ``toy``), a
        user task's factory ``"package.module:factory"`` (called with
        ``task_kwargs``), or a task object meeting the protocol
        (``aicsm_jax.tasks.protocol``; then ``task_kwargs`` stays empty). A
        name or factory string is recorded as it is; of a task object
        ``to_json`` records ``{"name", "type", "config"}``
        (``protocol.spec_record``: ``config`` is its ``config()`` or
        ``to_json()`` dict, where it has one), which the fingerprint hashes;
        a resumed study whose record differs is refused. ``from_json`` keeps
        that record, which names the task but cannot rebuild it.
      learner: the learner's settings.
      n_seeds: independent runs.
      seed: base seed; run i uses ``jax.random.fold_in(PRNGKey(seed), i)``.
      chunk: policy updates per chunk (progress and checkpoint granularity).
      task_kwargs: keyword arguments of the task (e.g. ``{"horizon": 1.0}``).
      batch_mode: ``auto`` | ``vmap`` | ``map`` for the seeds on one device.
      learners: empty for a study of ``learner``; else a *joint* study: several
        learners run as one program, each a learner name (``learner`` with
        that name) or a ``LearnerConfig``. Their configs may differ only in
        ``learners.JOINT_FIELDS`` (active and random, eq. 38's variants). Each
        learner's results go to its own folder (``parts``), written as the
        separate study of that learner would write them.
    """

    task: Any  # str (a name or "module:factory"), a task object, or its record
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    n_seeds: int = 2
    seed: int = 0
    chunk: int = 5
    task_kwargs: dict = field(default_factory=dict)
    batch_mode: str = "auto"
    learners: tuple = ()

    def to_json(self) -> dict:
        if isinstance(self.task, str | dict):
            d = dataclasses.asdict(self)
        else:  # a task object is recorded, never copied (asdict deep-copies)
            d = dataclasses.asdict(dataclasses.replace(self, task=""))
            d["task"] = protocol.spec_record(self.task)
        if not self.learners:  # a single study's spec (and fingerprint) as before
            del d["learners"]
        return canonical(d)

    def configs(self) -> tuple[LearnerConfig, ...]:
        """The learners' configs: ``learner`` alone, or one per ``learners`` entry."""
        if not self.learners:
            return (self.learner,)
        return tuple(
            c if isinstance(c, LearnerConfig) else self.learner.replace(learner=c)
            for c in self.learners
        )

    def parts(self) -> dict[str, StudySpec]:
        """Per learner, its folder name and the spec of the single study it equals.

        The folder is the learner's name (``active``, ``random``); a name that
        comes again gets ``_1``, ``_2``, ... in order.
        """
        out: dict[str, StudySpec] = {}
        for c in self.configs():
            name, k = c.learner, 0
            while name in out:
                k += 1
                name = f"{c.learner}_{k}"
            out[name] = dataclasses.replace(self, learner=c, learners=())
        return out

    @staticmethod
    def from_json(d: dict) -> StudySpec:
        """The spec of ``to_json``; ValueError for anything else."""
        try:
            d = dict(d)
            d["learner"] = LearnerConfig(**{**ADDED_FIELDS, **d["learner"]})
            d["learners"] = tuple(
                c if isinstance(c, str) else LearnerConfig(**{**ADDED_FIELDS, **c})
                for c in d.get("learners", ())
            )
            return StudySpec(**d)
        except (TypeError, KeyError, ValueError) as e:
            raise ValueError(f"not a study spec: {e}") from None

    def check(self) -> None:
        """Raises ValueError for settings that cannot run (before anything is built)."""
        for name in ("n_seeds", "chunk", "seed"):
            _validate.of_type(name, getattr(self, name), integer=True)
        _validate.at_least("n_seeds", self.n_seeds, 1)
        _validate.at_least("chunk", self.chunk, 1)
        # PRNGKey would keep the low 32 bits: 2**32 would silently be seed 0.
        _validate.require(
            0 <= self.seed < SEED_LIMIT,
            "seed",
            self.seed,
            f"lie in [0, 2**32 - 1] = [0, {SEED_LIMIT - 1}]",
        )
        self._check_task()
        for name, c in (("learner", self.learner),):
            if not isinstance(c, LearnerConfig):
                raise ValueError(  # noqa: TRY004 - check() raises ValueError
                    f"StudySpec.{name} must be a LearnerConfig (e.g. "
                    f"LearnerConfig(learner='active')), got {type(c).__name__} "
                    f"{c!r:.60}"
                )
        if not isinstance(self.learners, tuple | list):
            raise ValueError(  # noqa: TRY004
                "StudySpec.learners must be a tuple of learner names or "
                f"LearnerConfigs, got {type(self.learners).__name__}"
            )
        self.learner.validate()
        for c in self.learners:
            if isinstance(c, LearnerConfig):
                c.validate()
            elif isinstance(c, str):
                self.learner.replace(learner=c).validate()
            else:
                raise ValueError(  # noqa: TRY004
                    f"learners must be learner names or LearnerConfigs, got {c!r}"
                )

    def _check_task(self) -> None:
        """The form of ``task`` (the task itself is checked when it is built)."""
        if not isinstance(self.task_kwargs, dict):
            msg = f"task_kwargs must be a dict, got {self.task_kwargs!r}"
            raise ValueError(msg)  # noqa: TRY004 - check() raises ValueError
        if isinstance(self.task, str):
            if protocol.is_factory(self.task):
                protocol.check_factory_name(self.task)
            elif self.task not in TASK_NAMES:
                raise ValueError(
                    f"task must be one of {list(TASK_NAMES)} or "
                    f"'package.module:factory', got {self.task!r}"
                )
        elif isinstance(self.task, dict):
            if "name" not in self.task:
                raise ValueError(f"a recorded task object has a name, got {self.task}")
        elif self.task_kwargs:
            raise ValueError(
                f"task_kwargs {sorted(self.task_kwargs)} go with a task name or "
                "'module:factory', not with a task object (it is built already)"
            )

    @property
    def task_name(self) -> str:
        """The task's name (of an object or its record) or the string given."""
        return protocol.task_label(self.task)


def canonical(spec_json: dict) -> dict:
    """A spec's JSON without the ``ADDED_FIELDS`` that hold their old value."""
    d = normal_json(spec_json)

    def strip(c):
        if not isinstance(c, dict):
            return c
        return {
            k: v for k, v in c.items() if k not in ADDED_FIELDS or v != ADDED_FIELDS[k]
        }

    if isinstance(d.get("learner"), dict):
        d["learner"] = strip(d["learner"])
    if isinstance(d.get("learners"), list):
        d["learners"] = [strip(c) for c in d["learners"]]
    return d


def normal_json(obj):
    """``obj`` as JSON reads it back (tuples become lists, others strings)."""
    return json.loads(json.dumps(obj, default=str))


def fingerprint(spec: StudySpec | dict) -> str:
    """A short hash of a study's spec (a StudySpec or its ``to_json``).

    The seeds' keys follow from the spec, so equal fingerprints mean the same
    study, and the same numbers up to the device and versions.
    """
    d = spec.to_json() if isinstance(spec, StudySpec) else spec
    blob = json.dumps(
        {"format_version": FORMAT_VERSION, "spec": canonical(d)},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def fingerprints_of(spec_json: dict) -> set[str]:
    """Fingerprints a stored spec may carry: today's, and the hash of the spec
    as written, which is what a spec written while an ``ADDED_FIELDS`` entry
    was still part of the hash carries."""
    blob = json.dumps(
        {"format_version": FORMAT_VERSION, "spec": normal_json(spec_json)},
        sort_keys=True,
        default=str,
    )
    return {fingerprint(spec_json), hashlib.sha256(blob.encode()).hexdigest()[:16]}


def spec_diff(old: dict, new: dict) -> str:
    """The fields two spec JSONs differ in, as ``a.b: old -> new`` (a few)."""

    def flat(d, pre=""):
        if not isinstance(d, dict):
            return {pre: d}
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{pre}{k}."))
        return out

    a = {k.rstrip("."): v for k, v in flat(canonical(old)).items()}
    b = {k.rstrip("."): v for k, v in flat(canonical(new)).items()}
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k, "-") != b.get(k, "-"))
    shown = [f"{k}: {a.get(k, '(none)')!r} -> {b.get(k, '(none)')!r}" for k in keys[:4]]
    more = f" and {len(keys) - 4} more" if len(keys) > 4 else ""
    return "spec differs in " + "; ".join(shown) + more
