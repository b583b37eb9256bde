"""The task protocol: check_task names what is missing or mis-shaped, the
built-in tasks meet it, and studies and the command line take any task that does."""

import collections
import dataclasses
import json
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aicsm_jax import cli
from aicsm_jax.learners import LearnerConfig
from aicsm_jax.spec import fingerprint
from aicsm_jax.study import ResultsError, StudySpec, load_results, run_study
from aicsm_jax.tasks import TaskError, base, check_task, load_task, make_task, protocol
from aicsm_jax.tasks.base import RolloutResult, rewards_from
from aicsm_jax.tasks.toy import ToyTask


class Minimal:
    """The least a task provides: a 3-parameter policy over tau in 0..4."""

    name, units, n_params = "minimal", "m", 3
    tau_low, tau_high, tau0 = 0.0, 4.0, 2.0

    def __init__(self, scale: float = 1.0):
        self.tau_values = np.arange(5.0, dtype=np.float32)
        self.scale = scale

    def config(self) -> dict:
        return {"scale": self.scale}

    def demo_theta(self):
        return np.zeros(3, np.float32)

    def exploration_std(self):
        return np.full(3, 0.2, np.float32)

    def evaluate(self, thetas, taus):
        d = self.scale * jnp.sqrt(jnp.mean((thetas - taus[:, None] / 4) ** 2, axis=1))
        r_exp, r_lin = rewards_from(d, jnp.zeros_like(d))
        return RolloutResult(r_exp, r_lin, d, d < 0.05, jnp.zeros(d.shape, bool))


def _namespace(drop=(), **override):
    """A SimpleNamespace with Minimal's attributes, less ``drop``, plus ``override``."""
    t = Minimal()
    attrs = {a: getattr(t, a) for a in protocol.REQUIRED}
    for a in drop:
        del attrs[a]
    attrs.update(override)
    return types.SimpleNamespace(**attrs)


def test_the_minimal_task_passes_and_runs_without_a_rollout_method():
    t = Minimal()
    check_task(t)
    assert isinstance(t, protocol.Task)
    res = base.rollout(t, t.demo_theta(), [2.0])  # check_inputs + jit(evaluate)
    assert res.distance.shape == (1,) and float(res.distance[0]) == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"tau must lie in \[0, 4\] m"):
        base.rollout(t, t.demo_theta(), [5.0])


@pytest.mark.parametrize("attr", protocol.REQUIRED)
def test_each_missing_attribute_is_named(attr):
    with pytest.raises(TypeError, match=rf"lacks {attr} \("):
        check_task(_namespace(drop=(attr,)))


def _bad_evaluate(fields):
    def evaluate(thetas, taus):
        n = thetas.shape[0]
        out = {
            "reward_exp": jnp.zeros(n),
            "reward_lin": jnp.zeros(n),
            "distance": jnp.zeros(n),
            "success": jnp.zeros(n, bool),
            "diverged": jnp.zeros(n, bool),
        }
        out.update({k: v(n) for k, v in fields.items()})
        out = {k: v for k, v in out.items() if v is not None}
        return collections.namedtuple("Result", list(out))(**out)

    return evaluate


def _untraceable(thetas, taus):
    return Minimal().evaluate(np.asarray(thetas), taus)  # numpy on a tracer


@pytest.mark.parametrize(
    ("override", "error", "message"),
    [
        ({"name": 5}, TypeError, "name must be a str"),
        ({"units": None}, TypeError, "units must be a str"),
        ({"n_params": 0}, TypeError, "n_params must be an int >= 1, got 0"),
        ({"n_params": True}, TypeError, "n_params must be an int"),
        ({"n_params": 3.0}, TypeError, "n_params must be an int"),
        ({"evaluate": 1}, TypeError, "evaluate must be a method"),
        ({"tau_values": np.zeros((2, 2, 2))}, ValueError, r"\(K,\) or \(K, k\)"),
        ({"tau_values": np.zeros(0)}, ValueError, r"got shape \(0,\)"),
        ({"tau_values": np.array(["a", "b"])}, TypeError, "real numbers"),
        ({"tau_values": np.array([0.0, np.nan])}, ValueError, "NaN"),
        ({"tau_low": np.zeros(2)}, ValueError, r"tau_low must be a real number"),
        ({"tau_high": "x"}, TypeError, "tau_high must be a real number"),
        ({"tau_high": 3.0}, ValueError, r"must lie in \[tau_low, tau_high\]"),
        ({"tau0": 2.5}, ValueError, "tau0 = 2.5 must be one of tau_values"),
        ({"demo_theta": lambda: np.zeros(4)}, ValueError, r"shape \(3,\).*\(4,\)"),
        ({"demo_theta": lambda: 1 / 0}, TypeError, "demo_theta.. failed"),
        ({"exploration_std": lambda: -np.ones(3)}, ValueError, ">= 0"),
        ({"exploration_std": lambda: np.full(3, np.nan)}, ValueError, "NaN"),
        (
            {"evaluate": lambda th, ta: (th[:, 0], th[:, 0])},
            TypeError,
            r"tuple without \['reward_exp'",
        ),
        (
            {"evaluate": _bad_evaluate({"reward_exp": lambda n: jnp.zeros((n, 1))})},
            ValueError,
            r"reward_exp must have shape \(2,\), got \(2, 1\)",
        ),
        (
            {"evaluate": _bad_evaluate({"success": lambda n: jnp.zeros(n)})},
            TypeError,
            "success must have a bool dtype, got float32",
        ),
        (
            {"evaluate": _bad_evaluate({"distance": lambda n: jnp.zeros(n, int)})},
            TypeError,
            "distance must have a floating dtype",
        ),
        (
            {"evaluate": _bad_evaluate({"diverged": lambda n: None})},
            TypeError,
            r"without \['diverged'\]",
        ),
        ({"evaluate": _untraceable}, TypeError, "cannot be traced by JAX"),
    ],
)
def test_each_wrong_attribute_gets_its_message(override, error, message):
    with pytest.raises(error, match=message) as e:
        check_task(_namespace(**override))
    assert isinstance(e.value, TaskError)


def test_the_check_runs_no_physics():
    calls = []

    def physics(thetas):
        calls.append(thetas.shape)
        return np.zeros(thetas.shape[0], np.float32)

    def evaluate(thetas, taus):
        shape = jax.ShapeDtypeStruct((thetas.shape[0],), jnp.float32)
        d = jax.pure_callback(physics, shape, thetas, vmap_method="broadcast_all")
        return Minimal().evaluate(thetas, taus)._replace(distance=d)

    t = _namespace(evaluate=evaluate)
    check_task(t)
    assert calls == []  # traced by jax.eval_shape, never run
    jax.jit(t.evaluate)(jnp.zeros((2, 3)), jnp.zeros(2))
    assert calls == [(2, 3)]


def test_vector_task_parameters_are_checked_with_n_by_k_taus():
    seen = []
    grid = np.stack(np.meshgrid([0.0, 1.0, 2.0], [10.0, 20.0]), -1).reshape(-1, 2)

    def evaluate(thetas, taus):
        seen.append(taus.shape)
        return Minimal().evaluate(thetas, taus[:, 0])

    def vec(**kw):
        base = {
            "tau_values": grid,
            "tau_low": np.array([0.0, 10.0]),
            "tau_high": np.array([2.0, 20.0]),
            "tau0": np.array([1.0, 20.0]),
            "evaluate": evaluate,
        }
        return _namespace(**{**base, **kw})

    check_task(vec())
    assert seen == [(2, 2)]  # (n, k) task parameters
    with pytest.raises(ValueError, match=r"tau0 must have shape \(2,\)"):
        check_task(vec(tau0=np.zeros(3)))
    with pytest.raises(ValueError, match="must be one of tau_values"):
        check_task(vec(tau0=np.array([1.5, 20.0])))
    with pytest.raises(ValueError, match=r"must lie in \[tau_low, tau_high\]"):
        check_task(vec(tau_high=np.array([2.0, 15.0])))


@pytest.mark.parametrize(
    ("name", "kw"),
    [
        ("toy", {}),
        ("ball_in_cup", {"backend": "c", "horizon": 0.1}),
        ("basketball", {"backend": "c", "horizon": 0.1}),
        ("basketball", {"horizon": 0.1}),  # MJX: traced, not compiled or run
    ],
)
def test_the_built_in_tasks_meet_the_protocol(name, kw):
    task = make_task(name, **kw)
    check_task(task)
    assert isinstance(task, protocol.Task)


def test_load_task_errors_name_what_went_wrong():
    with pytest.raises(ValueError, match="one of .*'toy'.*got 'toi'"):
        load_task("toi")
    with pytest.raises(ValueError, match="cannot import module 'no_such_pkg_x.tasks'"):
        load_task("no_such_pkg_x.tasks:make")
    with pytest.raises(ValueError, match="has no 'nope'"):
        load_task("aicsm_jax.tasks.toy:nope")
    with pytest.raises(TypeError, match="'np' is not callable"):
        load_task("aicsm_jax.tasks.toy:np")
    with pytest.raises(ValueError, match="needs a module path and a factory"):
        load_task("aicsm_jax.tasks.toy:")
    with pytest.raises(TypeError, match="lacks name"):
        load_task("builtins:dict")  # a factory whose object is no task
    with pytest.raises(ValueError, match=r"ToyTask\(\*\*\{'colour': 1\}\) failed"):
        load_task("aicsm_jax.tasks.toy:ToyTask", colour=1)
    with pytest.raises(ValueError, match="task_kwargs .* go with a task name"):
        load_task(Minimal(), horizon=1.0)
    task = load_task("aicsm_jax.tasks.toy:ToyTask", n_params=5)
    assert isinstance(task, ToyTask) and task.n_params == 5


def test_the_spec_records_a_task_object_by_name_class_and_config():
    spec = StudySpec(task=Minimal(), n_seeds=2)
    spec.check()
    d = spec.to_json()
    assert d["task"] == {
        "name": "minimal",
        "type": f"{__name__}.Minimal",
        "config": {"scale": 1.0},
    }
    json.dumps(d)  # JSON as it is
    assert fingerprint(spec) == fingerprint(StudySpec(task=Minimal(), n_seeds=2))
    assert fingerprint(spec) != fingerprint(StudySpec(task=Minimal(2.0), n_seeds=2))
    assert spec.task_name == "minimal"
    back = StudySpec.from_json(json.loads(json.dumps(d)))
    assert back.task == d["task"] and fingerprint(back) == fingerprint(spec)
    with pytest.raises(ValueError, match="run or resume it with that object"):
        run_study(back, progress=None)
    with pytest.raises(ValueError, match="not with a task object"):
        StudySpec(task=Minimal(), task_kwargs={"horizon": 1.0}).check()
    with pytest.raises(ValueError, match="task must be one of"):
        StudySpec(task="bogus").check()
    with pytest.raises(TypeError, match="lacks evaluate"):
        run_study(StudySpec(task=_namespace(drop=("evaluate",))), progress=None)


def test_run_study_takes_a_task_object_and_resume_refuses_another(tmp_path):
    cfg = LearnerConfig(
        n_updates=3, n_init_updates=2, n_rollouts=3, n_best=3, gp_steps=5
    )
    spec = StudySpec(task=Minimal(), learner=cfg, n_seeds=2, chunk=3)
    hist = run_study(spec, tmp_path / "s", progress=None)
    assert hist["reward_exp"].shape == (2, 3, 5)
    assert np.all(np.isfinite(hist["reward_exp"]))
    assert np.all(hist["task"][:, :2] == 2.0)  # the initial run is on tau0
    res = load_results(tmp_path / "s")
    assert res["meta"]["spec"]["task"]["config"] == {"scale": 1.0}
    again = run_study(spec, tmp_path / "s", resume=True, progress=None)
    np.testing.assert_array_equal(again["sp_exp"], hist["sp_exp"])
    other = dataclasses.replace(spec, task=Minimal(2.0))
    with pytest.raises(ResultsError, match="different study"):
        run_study(other, tmp_path / "s", resume=True, progress=None)


@pytest.mark.parametrize(
    ("task", "message"),
    [
        ("no_such_pkg_x:make", "cannot import module 'no_such_pkg_x'"),
        ("aicsm_jax.tasks.toy:nope", "has no 'nope'"),
        ("builtins:dict", "lacks name"),
    ],
)
def test_the_cli_gives_one_line_errors_for_bad_user_tasks(tmp_path, task, message):
    for argv in (
        ["run", "--task", task, "--out", str(tmp_path / "s"), "--quiet"],
        ["rollout", "--task", task, "--tau", "1"],
        ["experiment", "active-vs-random", "--task", task, "--scale", "small"]
        + ["--out", str(tmp_path / "e"), "--no-compile-cache"],
    ):
        with pytest.raises(SystemExit, match=message) as e:
            cli.main(argv)
        assert str(e.value).startswith("error: "), argv


def test_the_cli_refuses_a_task_that_is_neither_name_nor_factory(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["run", "--task", "toi", "--out", "x"])
    assert e.value.code == 2
    assert "'package.module:factory', got 'toi'" in capsys.readouterr().err


def make_minimal(scale: float = 1.0):
    """A factory, found as ``test_task_protocol:make_minimal`` under pytest."""
    return Minimal(scale)


def test_the_experiments_name_a_user_task_by_its_factory_and_folder_by_its_name():
    from aicsm_jax.experiments import studies
    from aicsm_jax.experiments.task_cache import TaskCache

    o = types.SimpleNamespace(
        seeds=2, seed=0, batch_mode="auto", horizon=None, backend="mjx",
        physics=None, toy_params=None,
    )  # fmt: skip
    name = f"{__name__}:make_minimal"
    tasks = TaskCache()
    task = tasks.get(name, o)
    assert isinstance(task, Minimal) and tasks.get(name, o) is task
    assert tasks.folder(name) == "minimal"
    assert tasks.folder("basketball") == "basketball"
    assert tasks.source(task.name) == name
    cfg = LearnerConfig(n_updates=4)
    spec = studies.make_spec(task.name, cfg, o, source=tasks.source(task.name))
    assert spec.task == name and spec.task_kwargs == {}
    assert studies.make_spec("toy", LearnerConfig(n_updates=4), o).task == "toy"
    with pytest.raises(ValueError, match="'toy', as a built-in task is"):
        tasks.get("aicsm_jax.tasks.toy:ToyTask", o)


def test_optional_capabilities_are_named_where_they_are_needed():
    with pytest.raises(TypeError, match="rendering needs .* has no qpos_trajectory"):
        protocol.require(Minimal(), cli.RENDER_NEEDS, "rendering")
    protocol.require(make_task("toy"), ("evaluate", "optimum|nothing"), "x")


def test_the_cli_rolls_out_a_user_task_without_a_rollout_method(capsys):
    name = f"{__name__}:make_minimal"
    assert cli.main(["rollout", "--task", name, "--tau", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["task"] == name and out["distance"] == pytest.approx(0.5)
    with pytest.raises(SystemExit, match=r"tau must lie in \[0, 4\] m"):
        cli.main(["rollout", "--task", name, "--tau", "9"])


def test_the_clis_task_list_is_the_registry():
    """cli.TASKS (kept literal so the CLI starts without importing the tasks)
    names every built-in task."""
    from aicsm_jax import cli
    from aicsm_jax.tasks import TASK_NAMES

    assert sorted(cli.TASKS) == sorted(TASK_NAMES)
