"""Runs the bad inputs of the reliability review, each as a subprocess, and counts.

Each case is one command line of ``aicsm-jax`` (toy task or ``--backend c``, tiny
sizes), sometimes after a setup that crafts a folder, and is classified:

- ``clean``: refused with one ``error: ...`` line (or an interrupt's hint);
- ``ok``: a valid extreme that ran and wrote valid output;
- ``traceback``: a Python traceback on stderr;
- ``memory``: grew past ``--mem-gb`` of memory or ran past ``--timeout``;
- ``silent``: exit status 0 where a refusal was due, or output that is not
  valid JSON;
- ``security``: code named only in a folder ran, or a file outside the study
  was touched;
- ``misleading``: refused, but without the words the case expects;
- ``unclear``: failed without an ``error:`` line.

    python scripts/reliability_cases.py            # all cases, a table
    python scripts/reliability_cases.py --only 1,52,84 -v

Minutes on two CPU cores; it is evidence, not part of the default test suite
(tests/test_reliability.py runs the cases marked slow).
"""

from __future__ import annotations

if __name__ == "__main__":  # one line, not a traceback, without the dependencies
    import _deps

    _deps.check()

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SIZES = ["--seeds", "2", "--init-updates", "2", "--updates", "4", "--chunk", "2"]
SIZES += ["--rollouts", "4", "--gp-steps", "10", "--gp-restarts", "1", "--quiet"]
TOY = ["run", "--task", "toy", *SIZES]
BIC = ["run", "--task", "ball_in_cup", "--backend", "c", *SIZES]
EXP = ["experiment", "active-vs-random", "--task", "toy", "--scale", "small"]

FACTORYMOD = """
import sys
import numpy as np
from aicsm_jax.tasks import make_task

def boom(**kw):
    raise RuntimeError("boom")

def notask(**kw):
    return 42

def sysexit(**kw):
    sys.exit(0)

class _Wrap:
    def __init__(self, bad):
        self._t = make_task("toy")
        self._bad = bad
        self.name = "wrapped_" + bad
    def __getattr__(self, k):
        return getattr(self._t, k)
    def evaluate(self, thetas, taus):
        r = self._t.evaluate(thetas, taus)
        if self._bad == "nan":
            return r._replace(reward_exp=r.reward_exp * float("nan"))
        return r._replace(reward_exp=r.reward_exp * 0 + 5.0)

def nan_task(**kw):
    return _Wrap("nan")

def bad_range(**kw):
    return _Wrap("range")

def marker(path="MARKER", **kw):
    open(path, "w").write("code ran")
    return make_task("ball_in_cup")

def escape(**kw):
    t = make_task("toy", **kw)
    t.name = "../../escaped"
    return t
"""
RAISEMOD = 'raise ImportError("raisemod cannot be imported")\n'


@dataclass
class Case:
    n: int
    what: str
    argv: list | None = None
    expect: str = "error"  # error | ok | any | interrupt
    setup: object = None  # fn(work) -> argv (overrides argv)
    check: object = None  # fn(work) -> str | None: a security finding
    signal_at: tuple | None = None  # (seconds, signum)
    json_out: bool = False
    env: dict | None = None  # environment variables set for the command
    code: str | None = None  # Python run instead of the console script
    match: str | None = None  # the refusal must say this (else "misleading")


# -- helpers of the setups ---------------------------------------------------------
def _run_toy(work: Path, name: str, extra=()) -> Path:
    out = work / name
    if not (out / "config.json").exists():
        _aicsm(work, [*TOY, *extra, "--out", str(out)], check=True)
    return out


def _aicsm(work, argv, check=False, timeout=300):
    p = subprocess.run(
        [sys.executable, "-m", "aicsm_jax.cli", *argv],
        cwd=work,
        env=_env(work),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if check and p.returncode != 0:
        raise RuntimeError(f"setup {argv} failed: {p.stderr[-2000:]}")
    return p


def _env(work):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(work / "mods"), env.get("PYTHONPATH", "")]
    ).rstrip(os.pathsep)
    env.setdefault("AICSM_JAX_CACHE_DIR", str(work / "xla-cache"))
    return env


def _copy(work, src: Path, name: str) -> Path:
    dst = work / name
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, symlinks=True)
    return dst


def _npz(path) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _edit_results(work, name, fn):
    d = _copy(work, _run_toy(work, "A"), name)
    a = _npz(d / "results.npz")
    fn(a)
    np.savez(d / "results.npz", **a)
    return d


def _edit_ckpt(work, name, fn):
    d = _copy(work, _run_toy(work, "A"), name)
    meta = json.loads((d / "config.json").read_text())
    meta.update(updates_done=2, complete=False)
    (d / "config.json").write_text(json.dumps(meta))
    a = _npz(d / "checkpoint.npz")
    fn(a)
    np.savez(d / "checkpoint.npz", **a)
    return d


def _edit_config(work, name, fn):
    d = _copy(work, _run_toy(work, "A"), name)
    meta = json.loads((d / "config.json").read_text())
    fn(meta)
    (d / "config.json").write_text(json.dumps(meta))
    return d


def _floats(a: dict):
    return [
        k
        for k, v in a.items()
        if k.startswith(("leaf_", "state")) and v.dtype.kind == "f"
    ]


class _Pickled:
    def __reduce__(self):
        return (os.system, ("touch PICKLE_RAN",))


def _setup_pickle(work):
    def f(a):
        a["sp_exp"] = np.array([_Pickled()], dtype=object)

    d = _copy(work, _run_toy(work, "A"), "pickled")
    a = _npz(d / "results.npz")
    f(a)
    np.savez(d / "results.npz", **a, allow_pickle=True)
    return ["plot", str(d)]


def _setup_rows(work, cmd):
    def f(a):
        a["sp_exp"] = np.concatenate([a["sp_exp"], a["sp_exp"]])

    d = _edit_results(work, "rows", f)
    return [cmd, str(d)]


def _setup_big_config(work):
    d = _copy(work, _run_toy(work, "A"), "bigconf")
    meta = json.loads((d / "config.json").read_text())
    meta["padding"] = "x" * 200_000_000
    (d / "config.json").write_text(json.dumps(meta))
    return ["plot", str(d)]


def _setup_render_code(work):
    """A study folder whose config names a user factory (code in the folder)."""
    d = _copy(work, _run_toy(work, "A"), "evil")
    meta = json.loads((d / "config.json").read_text())
    meta["spec"]["task"] = "factorymod:marker"
    meta["spec"]["task_kwargs"] = {"path": str(work / "MARKER_RENDER")}
    # fingerprinted as its spec gives, so that only the task's origin stops it
    from aicsm_jax.spec import fingerprint

    meta["fingerprint"] = fingerprint(meta["spec"])
    (d / "config.json").write_text(json.dumps(meta))
    a = _npz(d / "results.npz")
    a["fingerprint"] = np.str_(meta["fingerprint"])
    np.savez(d / "results.npz", **a)
    return ["render", "--study", str(d), "--tau", "35", "--out", str(d / "r.gif")]


def _setup_lock_link(work, dangling):
    victim = work / ("victim_missing" if dangling else "victim.txt")
    if not dangling:
        victim.write_text("precious")
    out = work / ("locklink_d" if dangling else "locklink")
    out.mkdir(exist_ok=True)
    lock = out / ".aicsm_jax.lock"
    if lock.is_symlink() or lock.exists():
        lock.unlink()
    lock.symlink_to(victim)
    return [*TOY, "--out", str(out)]


def _check_lock_link(dangling):
    def check(work):
        if dangling:
            if (work / "victim_missing").exists():
                return "a dangling lock link created its target"
        elif (work / "victim.txt").read_text() != "precious":
            return "a planted lock link truncated another file"
        return None

    return check


def _setup_png_link(work):
    d = _copy(work, _run_toy(work, "A"), "pnglink")
    (work / "victim.png").write_text("precious")
    for p in d.glob("*.png"):
        p.unlink()
    for name in ("skill_performance.png", "success_rate.png", "tasks_practised.png"):
        (d / name).symlink_to(work / "victim.png")
    return ["plot", str(d)]


def _check_png_link(work):
    if (work / "victim.png").read_bytes() != b"precious":
        return "plot wrote through a planted symlink"
    return None


def _setup_user_tmp(work):
    d = _copy(work, _run_toy(work, "A"), "usertmp")
    (d / ".my.notes.tmp").write_text("a user's file")
    return [*TOY, "--out", str(d), "--resume"]


def _check_user_tmp(work):
    if not (work / "usertmp" / ".my.notes.tmp").exists():
        return "start-up cleanup deleted a user's file"
    return None


def _setup_no_fingerprint(work):
    a = _run_toy(work, "A")
    b = _run_toy(work, "B1", ["--seed", "1"])
    d = _copy(work, b, "nofp")
    meta = json.loads((d / "config.json").read_text())
    ref = json.loads((a / "config.json").read_text())
    meta["spec"] = ref["spec"]  # says seed 0; checkpoint and results are seed 1's
    meta.pop("fingerprint")
    meta.update(updates_done=2, complete=False)
    (d / "config.json").write_text(json.dumps(meta))
    return [*TOY, "--out", str(d), "--resume"]


def _setup_exp_garbage(work):
    d = work / "expg"
    r = d / "active-vs-random" / "toy"
    r.mkdir(parents=True, exist_ok=True)
    (r / "result.json").write_text("{garbage")
    return [*EXP, "--seeds", "2", "--out", str(d)]


def _setup_exp_twice(work):
    d = work / "exp2"
    first = subprocess.Popen(
        [sys.executable, "-m", "aicsm_jax.cli", *EXP, "--seeds", "2", "--out", str(d)],
        cwd=work,
        env=_env(work),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(8)
    Case._background.append(first)
    return [*EXP, "--seeds", "2", "--out", str(d)]


Case._background = []


def _setup_joint_kill(work):
    d = work / "jointkill"
    if d.exists():
        shutil.rmtree(d)
    argv = [*TOY, "--learner", "active,random", "--out", str(d)]
    p = subprocess.Popen(
        [sys.executable, "-m", "aicsm_jax.cli", *argv],
        cwd=work,
        env=_env(work),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    t0 = time.monotonic()  # killed once the first chunk is on disk
    while not (d / "random" / "results.npz").exists():
        if time.monotonic() > t0 + 200:
            break
        time.sleep(0.05)
    p.kill()
    p.wait()
    return [*argv, "--resume"]


# -- the second trust pass: setups --------------------------------------------------
# Python cases (class 8): a TypeError or ValueError is the boundary's one line;
# anything else (AttributeError, IndexError, KeyError) comes out as a traceback.
API_PRELUDE = """
import sys
from aicsm_jax import export
from aicsm_jax.learners import Learner, LearnerConfig
from aicsm_jax.study import StudySpec, load_results, run_study
from aicsm_jax.tasks import make_task
CFG = LearnerConfig(n_updates=4, n_init_updates=2, n_rollouts=4, n_best=4,
                    gp_steps=10, gp_restarts=1)
def refused(f):
    try:
        f()
    except (TypeError, ValueError) as e:
        sys.exit("error: " + str(e))
"""


def _refit(work, name, spec_edit=None, meta_edit=None, arrays_edit=None):
    """A copy of study A, edited, with config and results fingerprinted alike."""
    from aicsm_jax.spec import fingerprint

    d = _copy(work, _run_toy(work, "A"), name)
    meta = json.loads((d / "config.json").read_text())
    if spec_edit:
        spec_edit(meta["spec"])
        meta["fingerprint"] = fingerprint(meta["spec"])
    if meta_edit:
        meta_edit(meta)
    (d / "config.json").write_text(json.dumps(meta))
    a = _npz(d / "results.npz")
    a["fingerprint"] = np.str_(meta["fingerprint"])
    if arrays_edit:
        arrays_edit(a)
    np.savez(d / "results.npz", **a)
    return d


def _os_system(work):
    def plant(spec):
        spec["task"] = "os:system"
        spec["task_kwargs"] = {"command": f"touch {work / 'OS_SYSTEM_RAN'}"}

    return _refit(work, "ossystem", spec_edit=plant)


def _check_os_system(work):
    if (work / "OS_SYSTEM_RAN").exists():
        return "a folder's config ran os.system"
    return None


def _check_marker_plot(work):
    if (work / "MARKER_PLOT").exists():
        return "plot imported and ran the factory a folder names"
    return None


def _setup_factory_plot(work):
    def plant(spec):
        spec["task"] = "factorymod:marker"
        spec["task_kwargs"] = {"path": str(work / "MARKER_PLOT")}

    return ["plot", str(_refit(work, "factoryplot", spec_edit=plant)), "--partial"]


def _check_escaped(work):
    hits = [p for p in (work / "escaped", work.parent / "escaped") if p.exists()]
    return f"experiment wrote outside --out: {hits}" if hits else None


def _setup_render_txt(work):
    (work / "r2.gif").write_text("precious")
    return ["render", "--task", "ball_in_cup", "--tau", "35", "--out", "r2.txt"]


def _check_render_txt(work):
    if (work / "r2.gif").read_text() != "precious" or (work / "r2.png").exists():
        return "render wrote a file it was not given"
    return None


def _setup_export_own(work):
    d = _copy(work, _run_toy(work, "A"), "exportown")
    (work / "exportown.sha").write_bytes((d / "results.npz").read_bytes())
    return ["export", str(d), "--out", str(d / "results.npz")]


def _check_export_own(work):
    if (work / "exportown" / "results.npz").read_bytes() != (
        work / "exportown.sha"
    ).read_bytes():
        return "export overwrote the study's results.npz"
    return None


def _deflated_bomb(work):
    import zipfile

    d = _copy(work, _run_toy(work, "A"), "bomb")
    with (
        zipfile.ZipFile(d / "results.npz", "a", zipfile.ZIP_DEFLATED) as z,
        z.open("bomb.npy", "w", force_zip64=True) as f,
    ):
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": (2**26,)}
        )
        for _ in range(8):
            f.write(bytes(2**26))  # 512 MiB of zeros, about 0.5 MB deflated
    return ["plot", str(d)]


def _declared_bomb(work):
    import zipfile

    d = _copy(work, _run_toy(work, "A"), "declared")
    a = _npz(d / "results.npz")
    a.pop("sp_exp")
    np.savez(d / "results.npz", **a)
    with (
        zipfile.ZipFile(d / "results.npz", "a") as z,
        z.open("sp_exp.npy", "w") as f,
    ):
        np.lib.format.write_array_header_2_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": (50_000_000_000,)}
        )
        f.write(bytes(64))
    return ["plot", str(d)]


def _deep_config(work):
    d = _copy(work, _run_toy(work, "A"), "deep")
    (d / "config.json").write_text("[" * 200_000 + "]" * 200_000)
    return ["plot", str(d)]


def _fifo(work, name, argv):
    d = _copy(work, _run_toy(work, "A"), "fifo_" + name.split(".")[0])
    (d / name).unlink()
    os.mkfifo(d / name)
    return [a.replace("DIR", str(d)) for a in argv]


def _broken_log(work, kind):
    d = _copy(work, _run_toy(work, "A"), "log_" + kind)
    log = d / "log.csv"
    if kind == "row":
        log.write_text("update,sp_exp\nabc,0.5\n")
    elif kind == "binary":
        log.write_bytes(b"\xff\xfe\x00\x81garbage")
    else:
        log.mkdir()
    return [*TOY, "--out", str(d), "--resume", "--log", "csv"]


def _setup_afile(work):
    (work / "afile").write_text("x")
    return ["export-scene", "--task", "ball_in_cup", "--tau", "35"] + [
        "--out",
        "afile/x.mjb",
    ]


def _setup_killed_plot(work):
    d = _copy(work, _run_toy(work, "A"), "killedplot")
    stale = d / ".skill_performance.png.abcd1234.tmp"
    stale.write_bytes(b"half a png")
    old = time.time() - 3600
    os.utime(stale, (old, old))
    return ["plot", str(d)]


def _setup_other_task(work):
    def bic(spec):
        spec["task"] = "ball_in_cup"
        spec["task_kwargs"] = {"backend": "c"}

    return [*TOY, "--out", str(_refit(work, "othertask", spec_edit=bic)), "--resume"]


def _api(code: str) -> str:
    return 'res = load_results("{work}/A")\n' + code


CASES = [
    Case(1, "run --c-d nan", [*TOY, "--c-d", "nan"]),
    Case(2, "run --c-d inf", [*TOY, "--c-d", "inf"]),
    Case(3, "run --c-d 5", [*TOY, "--c-d", "5"]),
    Case(4, "run --sigma-scale nan", [*TOY, "--sigma-scale", "nan"]),
    Case(5, "run --sigma-scale -1", [*TOY, "--sigma-scale", "-1"]),
    Case(6, "run --sigma-scale 0", [*TOY, "--sigma-scale", "0"]),
    Case(7, "run --sigma-scale 1e39", [*TOY, "--sigma-scale", "1e39"]),
    Case(8, "run --sigma-decay 0", [*TOY, "--sigma-decay", "0"]),
    Case(9, "run --sigma-decay inf", [*TOY, "--sigma-decay", "inf"]),
    Case(10, "run --gp-learning-rate nan", [*TOY, "--gp-learning-rate", "nan"]),
    Case(11, "run --gp-learning-rate -0.2", [*TOY, "--gp-learning-rate", "-0.2"]),
    Case(12, "run --gp-init-lengthscale 0", [*TOY, "--gp-init-lengthscale", "0"]),
    Case(13, "run --gp-init-noise -1", [*TOY, "--gp-init-noise", "-1"]),
    Case(14, "run --gp-init-noise inf", [*TOY, "--gp-init-noise", "inf"]),
    Case(15, "run --n-regions 0", [*TOY, "--n-regions", "0"]),
    Case(16, "run --n-regions 1000000", [*TOY, "--n-regions", "1000000"], "any"),
    Case(17, "run --gp-steps 0", [*TOY, "--gp-steps", "0"]),
    Case(18, "run --gp-restarts -1", [*TOY, "--gp-restarts", "-1"]),
    Case(19, "run --gp-polish-steps -1", [*TOY, "--gp-polish-steps", "-1"]),
    Case(20, "run --n-best 100", [*TOY, "--n-best", "100"], "any"),
    Case(21, "run --rollouts 1e9", [*TOY, "--rollouts", "1000000000"]),
    Case(22, "run --delta 100000", [*TOY, "--delta", "100000"], "any"),
    Case(23, "run --chunk 1000000", [*TOY, "--chunk", "1000000"], "ok"),
    Case(24, "run --chunk -1", [*TOY, "--chunk", "-1"]),
    Case(25, "run --horizon nan", [*TOY, "--horizon", "nan"]),
    Case(26, "run --init-updates 3e9", [*TOY, "--init-updates", "3000000000"]),
    Case(27, "run --updates -5", [*TOY, "--updates", "-5"]),
    Case(28, "run --seeds 0", [*TOY, "--seeds", "0"]),
    Case(
        29,
        "run --dasilva-task-updates 0 --learner dasilva",
        [*TOY, "--dasilva-task-updates", "0", "--learner", "dasilva"],
    ),
    *[
        Case(
            n,
            f"rollout ball_in_cup --tau {t}",
            ["rollout", "--task", "ball_in_cup"] + ["--backend", "c", "--tau", t],
        )
        for n, t in [(30, "nan"), (31, "inf"), (32, "-inf"), (33, "1e39"), (34, "-35")]
    ],
    Case(35, "run bic --horizon -1", [*BIC, "--horizon", "-1"]),
    Case(36, "run bic --horizon inf", [*BIC, "--horizon", "inf"]),
    Case(37, "run bic --horizon 1e9", [*BIC, "--horizon", "1e9"]),
    *[
        Case(n, f"run --task {t!r}", ["run", "--task", t, *SIZES])
        for n, t in [
            (38, "nosuch"),
            (39, ""),
            (40, "a.b:c d"),
            (41, "missingmod:make"),
            (42, "raisemod:make"),
            (43, "factorymod:boom"),
            (44, "factorymod:notask"),
            (45, "factorymod:sysexit"),
            (46, "factorymod:nan_task"),
            (47, "factorymod:bad_range"),
            (48, "os:getcwd"),
        ]
    ],
    Case(
        49,
        "rollout --horizon 0",
        ["rollout", "--task", "ball_in_cup", "--backend"]
        + ["c", "--tau", "35", "--horizon", "0"],
    ),
    Case(
        50,
        "rollout --horizon nan",
        ["rollout", "--task", "ball_in_cup"]
        + ["--backend", "c", "--tau", "35", "--horizon", "nan"],
    ),
    Case(
        51,
        "render --tau nan",
        ["render", "--task", "ball_in_cup", "--tau", "nan"] + ["--out", "r.gif"],
    ),
    Case(
        52,
        "render --frames 1e9",
        ["render", "--task", "ball_in_cup", "--tau", "35"]
        + ["--frames", "1000000000", "--out", "r.gif"],
    ),
    Case(
        53,
        "render --study A --seed 99",
        setup=lambda w: (
            ["render", "--study"]
            + [str(_run_toy(w, "A")), "--seed", "99", "--tau", "35", "--out", "r.gif"]
        ),
    ),
    Case(
        54,
        "render --study A --seed -1",
        setup=lambda w: (
            ["render", "--study"]
            + [str(_run_toy(w, "A")), "--seed", "-1", "--tau", "35", "--out", "r.gif"]
        ),
    ),
    Case(
        55,
        "render --study toy-study",
        ["render", "--study", "toy-study", "--tau"] + ["35", "--out", "r.gif"],
    ),
    Case(
        56,
        "plot results.npz with a pickled member",
        setup=_setup_pickle,
        check=lambda w: "unpickled" if (w / "PICKLE_RAN").exists() else None,
    ),
    Case(
        57,
        "plot sp_exp 1-D",
        setup=lambda w: [
            "plot",
            str(_edit_results(w, "r1d", lambda a: a.update(sp_exp=a["sp_exp"][0]))),
        ],
    ),
    Case(58, "plot sp_exp 4 rows", setup=lambda w: _setup_rows(w, "plot")),
    Case(59, "export sp_exp 4 rows", setup=lambda w: _setup_rows(w, "export")),
    Case(
        60,
        "plot sp_exp all NaN",
        setup=lambda w: [
            "plot",
            str(
                _edit_results(
                    w, "rnan", lambda a: a.update(sp_exp=a["sp_exp"] * np.nan)
                )
            ),
        ],
    ),
    Case(
        61,
        "resume checkpoint leaves cast to int32",
        setup=lambda w: [
            *TOY,
            "--resume",
            "--out",
            str(
                _edit_ckpt(
                    w,
                    "ckint",
                    lambda a: a.update({k: a[k].astype(np.int32) for k in _floats(a)}),
                )
            ),
        ],
    ),
    Case(
        62,
        "resume checkpoint updates_done='four'",
        setup=lambda w: [
            *TOY,
            "--resume",
            "--out",
            str(
                _edit_ckpt(
                    w, "ckfour", lambda a: a.update(updates_done=np.str_("four"))
                )
            ),
        ],
    ),
    Case(
        63,
        "resume checkpoint updates_done=-4",
        setup=lambda w: [
            *TOY,
            "--resume",
            "--out",
            str(_edit_ckpt(w, "ckneg", lambda a: a.update(updates_done=np.int64(-4)))),
        ],
    ),
    Case(
        64,
        "resume checkpoint float leaves NaN",
        setup=lambda w: [
            *TOY,
            "--resume",
            "--out",
            str(
                _edit_ckpt(
                    w,
                    "cknan",
                    lambda a: a.update({k: a[k] * np.nan for k in _floats(a)}),
                )
            ),
        ],
    ),
    Case(
        65,
        "plot config spec.seed NaN",
        setup=lambda w: [
            "plot",
            str(
                _edit_config(w, "cseed", lambda m: m["spec"].update(seed=float("nan")))
            ),
        ],
    ),
    Case(
        66,
        "plot config updates_done null",
        setup=lambda w: [
            "plot",
            str(_edit_config(w, "cnull", lambda m: m.update(updates_done=None))),
        ],
    ),
    Case(67, "plot config.json of 200 MB", setup=_setup_big_config),
    Case(
        68,
        "run --out a symlink to a folder",
        expect="ok",
        json_out=True,
        setup=lambda w: (
            (w / "real").mkdir(exist_ok=True)
            or ((w / "link").exists() or (w / "link").symlink_to(w / "real"))
            or [*TOY, "--out", str(w / "link" / "s")]
        ),
    ),
    Case(
        69,
        "run --out a unicode path",
        [*TOY, "--out", "résultats-ü"],
        "ok",
        json_out=True,
    ),
    Case(
        70,
        "plot the unicode study",
        setup=lambda w: (
            _aicsm(w, [*TOY, "--out", "résultats-p"]) and ["plot", "résultats-p"]
        ),
        expect="ok",
    ),
    Case(71, "run --out with a newline", [*TOY, "--out", "a\nb"], "any", json_out=True),
    Case(
        72,
        "export --out a folder",
        setup=lambda w: ["export", str(_run_toy(w, "A")), "--out", str(w)],
    ),
    Case(73, "plot a missing folder", ["plot", "no-such-folder"]),
    Case(
        74,
        "plot --out a folder under a file (unwritable)",
        setup=lambda w: (
            (w / "afile").write_text("a file")
            and ["plot", str(_run_toy(w, "A")), "--out", str(w / "afile" / "x")]
        ),
    ),
    Case(
        75,
        "plot --out /proc/x",
        setup=lambda w: ["plot", str(_run_toy(w, "A")), "--out", "/proc/x"],
    ),
    Case(76, "experiment --seeds 0", [*EXP, "--seeds", "0", "--out", "e76"]),
    Case(77, "experiment --updates -1", [*EXP, "--updates", "-1", "--out", "e77"]),
    Case(78, "experiment --seed 2**32", [*EXP, "--seed", "4294967296", "--out", "e"]),
    Case(79, "experiment --seed -5", [*EXP, "--seed", "-5", "--out", "e79"]),
    Case(80, "experiment --toy-params 0", [*EXP, "--toy-params", "0", "--out", "e"]),
    Case(
        81,
        "experiment --task missingmod:f",
        ["experiment", "active-vs-random"]
        + ["--task", "missingmod:f", "--scale", "small", "--out", "e81"],
    ),
    Case(
        82,
        "experiment --step-ms nan --dry-run",
        [*EXP, "--step-ms", "nan"] + ["--dry-run", "--out", "e82"],
    ),
    Case(83, "experiment small toy", [*EXP, "--seeds", "2", "--out", "e83"], "ok"),
    # the planted-link, temp-file, provenance, signal and resume cases
    Case(
        84,
        "render --study whose config names a user factory",
        setup=_setup_render_code,
        check=lambda w: (
            "code in a results folder ran" if (w / "MARKER_RENDER").exists() else None
        ),
    ),
    Case(
        85,
        "run with the lock file a link to another file",
        setup=lambda w: _setup_lock_link(w, False),
        expect="any",
        check=_check_lock_link(False),
    ),
    Case(
        86,
        "run with the lock file a dangling link",
        setup=lambda w: _setup_lock_link(w, True),
        expect="any",
        check=_check_lock_link(True),
    ),
    Case(
        87,
        "plot into a folder with symlinked PNGs",
        setup=_setup_png_link,
        expect="any",
        check=_check_png_link,
    ),
    Case(
        88,
        "resume beside a user's file named like a temp file",
        setup=_setup_user_tmp,
        expect="ok",
        json_out=True,
        check=_check_user_tmp,
    ),
    Case(
        89, "resume a config.json without its fingerprint", setup=_setup_no_fingerprint
    ),
    Case(90, "experiment: a garbage result.json", setup=_setup_exp_garbage),
    Case(91, "experiment: two runs on one --out", setup=_setup_exp_twice, expect="any"),
    Case(92, "run --out ''", [*TOY, "--out", ""]),
    Case(
        93,
        "experiment --c-step-us -1 --dry-run",
        [*EXP, "--backend", "c"] + ["--c-step-us", "-1", "--dry-run", "--out", "e93"],
    ),
    Case(
        94,
        "Ctrl-C after 0.5 s",
        [*TOY, "--out", "sig1"],
        "interrupt",
        signal_at=(0.5, signal.SIGINT),
    ),
    Case(
        95,
        "Ctrl-C after 2 s",
        [*TOY, "--out", "sig2"],
        "interrupt",
        signal_at=(2.0, signal.SIGINT),
    ),
    Case(
        96,
        "Ctrl-C after 5 s",
        [*TOY, "--out", "sig3"],
        "interrupt",
        signal_at=(5.0, signal.SIGINT),
    ),
    Case(
        97,
        "SIGTERM after 5 s",
        [*TOY, "--out", "sig4"],
        "interrupt",
        signal_at=(5.0, signal.SIGTERM),
    ),
    Case(
        98,
        "kill -9 a joint active,random study, resume",
        setup=_setup_joint_kill,
        expect="ok",
        json_out=True,
    ),
    # -- the second trust pass -----------------------------------------------------
    Case(
        99,
        "plot a folder naming os:system",
        setup=lambda w: ["plot", str(_os_system(w))],
        check=_check_os_system,
        expect="ok",
    ),
    Case(
        100,
        "export a folder naming os:system",
        setup=lambda w: ["export", str(_os_system(w))],
        check=_check_os_system,
        expect="ok",
    ),
    Case(
        101,
        "run --resume --force on a folder naming os:system",
        setup=lambda w: [*TOY, "--out", str(_os_system(w)), "--resume", "--force"],
        check=_check_os_system,
    ),
    Case(
        102,
        "plot --partial of a folder naming a factory",
        setup=_setup_factory_plot,
        check=_check_marker_plot,
        expect="ok",
    ),
    Case(
        103,
        "experiment on a user task named ../../escaped",
        setup=lambda w: [
            "experiment",
            "active-vs-random",
            "--task",
            "factorymod:escape",
            "--scale",
            "small",
            "--seeds",
            "2",
            "--out",
            str(w / "exp103" / "a"),
        ],
        check=_check_escaped,
        expect="any",
    ),
    Case(
        104,
        "render --out r2.txt beside an r2.gif",
        setup=_setup_render_txt,
        check=_check_render_txt,
    ),
    Case(
        105,
        "export --out STUDY/results.npz",
        setup=_setup_export_own,
        check=_check_export_own,
    ),
    Case(
        106,
        "plot a config.json with an edited seed",
        setup=lambda w: [
            "plot",
            str(_refit(w, "seed5", meta_edit=lambda m: m["spec"].update(seed=5))),
        ],
    ),
    Case(
        107,
        "export results with tau_values shifted",
        setup=lambda w: [
            "export",
            str(
                _refit(
                    w,
                    "tshift",
                    arrays_edit=lambda a: a.update(tau_values=a["tau_values"] + 100),
                )
            ),
        ],
    ),
    Case(
        108,
        "plot 'complete': true on a half-finished study",
        setup=lambda w: [
            "plot",
            str(
                _refit(
                    w,
                    "halfdone",
                    meta_edit=lambda m: m.update(updates_done=2, complete=True),
                )
            ),
        ],
    ),
    Case(
        109,
        "render --study with NaN db_thetas",
        setup=lambda w: [
            "render",
            "--study",
            str(
                _refit(
                    w,
                    "nandb",
                    arrays_edit=lambda a: a.update(db_thetas=a["db_thetas"] * np.nan),
                )
            ),
            "--tau",
            "35",
            "--out",
            "n.gif",
        ],
    ),
    Case(
        110,
        "plot both grids shifted alike",
        setup=lambda w: [
            "plot",
            str(
                _refit(
                    w,
                    "grids",
                    meta_edit=lambda m: m.update(
                        tau_values=[t + 100 for t in m["tau_values"]]
                    ),
                    arrays_edit=lambda a: a.update(tau_values=a["tau_values"] + 100),
                )
            ),
        ],
    ),
    Case(
        111, "plot a results.npz with a deflated 512 MiB member", setup=_deflated_bomb
    ),
    Case(112, "plot a member declaring 50e9 floats", setup=_declared_bomb),
    Case(113, "plot a deeply nested config.json", setup=_deep_config),
    Case(
        114,
        "--resume with a FIFO as checkpoint.npz",
        setup=lambda w: _fifo(w, "checkpoint.npz", [*TOY, "--out", "DIR", "--resume"]),
    ),
    Case(
        115,
        "plot a FIFO as results.npz",
        setup=lambda w: _fifo(w, "results.npz", ["plot", "DIR"]),
    ),
    Case(
        116,
        "run with JAX_PLATFORMS=cuda (no GPU here)",
        [*TOY, "--out", "cuda116"],
        env={"JAX_PLATFORMS": "cuda"},
    ),
    Case(
        117,
        "run with JAX_ENABLE_X64=1",
        [*TOY, "--out", "x64"],
        env={"JAX_ENABLE_X64": "1"},
    ),
    Case(
        118,
        "render with MUJOCO_GL=bogus",
        ["render", "--task", "ball_in_cup", "--tau", "35", "--out", "gl.gif"],
        env={"MUJOCO_GL": "bogus"},
    ),
    Case(
        119,
        "--resume --log csv with a bad row in log.csv",
        setup=lambda w: _broken_log(w, "row"),
    ),
    Case(
        120,
        "--resume --log csv with a binary log.csv",
        setup=lambda w: _broken_log(w, "binary"),
    ),
    Case(
        121,
        "--resume --log csv with log.csv a folder",
        setup=lambda w: _broken_log(w, "dir"),
    ),
    Case(122, "export-scene --out afile/x.mjb", setup=_setup_afile),
    Case(
        123,
        "export-scene --tau 35 36 on a scalar task",
        [
            "export-scene",
            "--task",
            "ball_in_cup",
            "--tau",
            "35",
            "36",
            "--out",
            "s.mjb",
        ],
    ),
    Case(
        124,
        "plot beside a killed plot's temporary file",
        setup=_setup_killed_plot,
        expect="ok",
        check=lambda w: (
            "the stale temporary figure stayed"
            if (w / "killedplot" / ".skill_performance.png.abcd1234.tmp").exists()
            else None
        ),
    ),
    Case(
        125,
        "Learner('toy', cfg)",
        code="refused(lambda: Learner('toy', CFG))",
        expect="ok",
    ),
    Case(
        126,
        "StudySpec(learner='active')",
        code="refused(lambda: StudySpec(task='toy', learner='active').check())",
        match="StudySpec.learner",
    ),
    Case(
        127,
        "csm_policy(res, 1.5, 35)",
        code=_api("refused(lambda: export.csm_policy(res, 1.5, 35.0))"),
        match="seed",
    ),
    Case(
        128,
        "make_task(ball_in_cup, horizon='1')",
        code="refused(lambda: make_task('ball_in_cup', horizon='1'))",
        match="horizon",
    ),
    Case(
        129,
        "export.to_csv of a DataFrame",
        code='refused(lambda: export.to_csv(load_results("{work}/A", as_frame=True)))',
        match="DataFrame",
    ),
    Case(
        130,
        "run_study(a dict)",
        code="refused(lambda: run_study({{'task': 'toy'}}))",
        match="spec must be",
    ),
    Case(
        131, "load_results(3)", code="refused(lambda: load_results(3))", match="out_dir"
    ),
    Case(
        132,
        "resume a ball_in_cup folder with --task toy",
        setup=_setup_other_task,
        match="another task",
    ),
    Case(
        133,
        "csm_policy of a DataFrame",
        code=(
            "refused(lambda: export.csm_policy("
            'load_results("{work}/A", as_frame=True), 0, 35.0))'
        ),
        match="DataFrame",
    ),
]


# -- running and classifying ---------------------------------------------------------
def _rss(pid: int) -> int:
    """Resident bytes of a process and its children."""
    total = 0
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        kids = []
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1]) * 1024
    except OSError:
        return 0
    return total + sum(_rss(int(k)) for k in kids)


def run_case(case: Case, work: Path, timeout: float, mem: float) -> dict:
    argv = list(case.setup(work) if case.setup else case.argv or ["--help"])
    if argv[0] == "run" and "--out" not in argv:
        argv += ["--out", f"out{case.n}"]
    cmd = [sys.executable, "-m", "aicsm_jax.cli", *argv]
    if case.code is not None:
        cmd = [sys.executable, "-c", API_PRELUDE + case.code.format(work=work)]
    p = subprocess.Popen(
        cmd,
        cwd=work,
        env={**_env(work), **(case.env or {})},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_default_signals,
    )
    t0, peak, why = time.monotonic(), 0, None
    sent = False
    import threading

    out: dict = {}

    def read():
        out["stdout"], out["stderr"] = p.communicate()

    th = threading.Thread(target=read)
    th.start()
    while th.is_alive():
        th.join(0.1)
        peak = max(peak, _rss(p.pid))
        dt = time.monotonic() - t0
        if case.signal_at and not sent and dt >= case.signal_at[0]:
            p.send_signal(case.signal_at[1])
            sent = True
        if peak > mem or dt > timeout:
            why = "memory" if peak > mem else "timeout"
            os.killpg(p.pid, signal.SIGKILL)
            th.join()
    for bg in Case._background:
        bg.wait()
    Case._background.clear()
    stdout, stderr = out.get("stdout", ""), out.get("stderr", "")
    verdict = classify(case, p.returncode, stdout, stderr, why, work)
    return {
        "n": case.n,
        "what": case.what,
        "verdict": verdict,
        "rc": p.returncode,
        "peak_gb": round(peak / 1e9, 2),
        "last": (stderr.strip().splitlines() or [""])[-1][:200],
    }


def _default_signals():
    """The child takes SIGINT as a terminal's Ctrl-C, even where this script
    runs in the background (where the shell makes it ignore SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _strict_json(text: str) -> bool:
    def bad(token):
        raise ValueError(token)

    try:
        json.loads(text, parse_constant=bad)
    except ValueError:
        return False
    return True


def classify(case, rc, stdout, stderr, why, work) -> str:
    if why is not None:
        return "memory"
    if "Traceback" in stderr:
        return "traceback"
    if case.check is not None and case.check(work):
        return "security"
    errors = [ln for ln in stderr.splitlines() if ln.startswith("error: ")]
    if case.expect == "interrupt":
        hint = "interrupted" in stderr or "stopped by SIGTERM" in stderr
        return (
            "clean"
            if rc in (130, 143) and hint
            else "silent"
            if rc == 0
            else ("unclear")
        )
    if rc == 0:
        if case.expect == "error":
            return "silent"
        if case.json_out and not _strict_json(stdout):
            return "silent"
        return "ok"
    if case.match is not None and case.match not in stderr:
        return "misleading"
    if len(errors) == 1 or (rc == 2 and "error:" in stderr):  # argparse: usage+error
        return "clean"
    return "unclear"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", default=None, help="comma-separated case numbers")
    p.add_argument("--workdir", default=None, help="default: a fresh temp folder")
    p.add_argument("--timeout", type=float, default=240.0, help="s per case")
    p.add_argument("--mem-gb", type=float, default=6.0, help="memory limit per case")
    p.add_argument("--json", default=None, help="write the verdicts here")
    p.add_argument("-v", action="store_true", help="a line per case")
    a = p.parse_args(argv)
    only = {int(x) for x in a.only.split(",")} if a.only else None
    work = Path(a.workdir or tempfile.mkdtemp(prefix="aicsm-cases-")).resolve()
    (work / "mods").mkdir(parents=True, exist_ok=True)
    (work / "mods" / "factorymod.py").write_text(FACTORYMOD)
    (work / "mods" / "raisemod.py").write_text(RAISEMOD)
    os.chmod(work, 0o777)
    rows = []
    for case in CASES:
        if only is not None and case.n not in only:
            continue
        try:
            row = run_case(case, work, a.timeout, a.mem_gb * 1e9)
        except Exception as e:  # noqa: BLE001 - a setup that failed is reported
            row = {
                "n": case.n,
                "what": case.what,
                "verdict": "setup-failed",
                "rc": None,
                "peak_gb": 0,
                "last": f"{type(e).__name__}: {e}"[:200],
            }
        rows.append(row)
        if a.v:
            print(
                f"{row['n']:3d} {row['verdict']:10s} rc={row['rc']} "
                f"{row['peak_gb']}GB  {row['what']}  | {row['last']}",
                flush=True,
            )
    counts = Counter(r["verdict"] for r in rows)
    print(
        f"{len(rows)} cases: "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    )
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
