"""The wheel: built offline from a copy of the sources with no setuptools
deprecation warning, it holds every module, the scenes and py.typed, and its
metadata has the SPDX license, the extras and the console script."""

import email
import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "aicsm_jax", "scenes")


def _setuptools_major() -> int:
    try:
        return int(metadata.version("setuptools").split(".")[0])
    except metadata.PackageNotFoundError:
        return 0


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    if _setuptools_major() < 77:
        pytest.skip("building offline needs setuptools >= 77 (the test extra)")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:  # a copy: the build writes build/ and *.egg-info
        path = ROOT / name
        if path.is_dir():
            ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    dist = tmp / "dist"
    # setuptools' own backend (what pip and build call), offline, with its
    # deprecation warnings (a license table or classifier, ...) made errors
    build = (
        "import sys, warnings\n"
        "from setuptools.warnings import SetuptoolsDeprecationWarning\n"
        "warnings.simplefilter('error', SetuptoolsDeprecationWarning)\n"
        "import setuptools.build_meta as backend\n"
        "print(backend.build_wheel(sys.argv[1]))\n"
    )
    cmd = [sys.executable, "-c", build, str(dist)]
    proc = subprocess.run(cmd, cwd=src, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (path,) = dist.glob("aicsm_jax-*.whl")
    return path


def test_wheel_holds_every_module_the_scenes_and_py_typed(wheel):
    path = wheel
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    modules = {
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "aicsm_jax").rglob("*.py")
        if "__pycache__" not in p.parts
    }
    assert modules <= names, sorted(modules - names)
    scenes = {f"aicsm_jax/scenes/{p.name}" for p in (ROOT / "scenes").glob("*.xml")}
    assert len(scenes) >= 5 and scenes <= names, sorted(scenes - names)
    assert "aicsm_jax/py.typed" in names
    assert not any(n.startswith(("tests/", "results", "docs/")) for n in names)


def test_wheel_metadata_has_the_spdx_license_extras_and_script(wheel):
    path = wheel
    with zipfile.ZipFile(path) as z:
        info = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        meta = email.message_from_bytes(z.read(info))
        entry = next(n for n in z.namelist() if n.endswith("entry_points.txt"))
        scripts = z.read(entry).decode()
    assert meta["License-Expression"] == "MIT"
    extras = set(meta.get_all("Provides-Extra"))
    assert {"test", "es", "tensorboard", "wandb", "gym", "video"} <= extras
    assert "aicsm-jax = aicsm_jax.cli:main" in scripts


@pytest.mark.slow  # a fresh venv from PyPI (network) and a compile: minutes
def test_wheel_installs_in_a_fresh_venv_and_runs_the_quick_start(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "pip"), "install", "-q"]
    pip += ["-c", str(ROOT / "constraints.txt"), str(wheel)]
    proc = subprocess.run(pip, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    where = tmp_path / "elsewhere"  # outside the repository: no sources near
    where.mkdir()
    out = where / "study"
    cmd = [str(venv / "bin" / "aicsm-jax"), "run", "--task", "ball_in_cup"]
    cmd += ["--backend", "c", "--horizon", "0.5", "--seeds", "2", "--updates", "2"]
    cmd += ["--init-updates", "2", "--rollouts", "4", "--chunk", "1"]
    cmd += ["--gp-steps", "5", "--gp-restarts", "1", "--quiet", "--no-compile-cache"]
    cmd += ["--log", "csv", "--out", str(out)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        cmd, cwd=where, env=env, capture_output=True, text=True, timeout=1200
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary["out"] == str(out)
    assert 0.0 <= summary["final_sp_exp_mean"] <= 1.0
    assert len((out / "log.csv").read_text().splitlines()) == 3  # header, 2 rows
    where_from = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import aicsm_jax; print(aicsm_jax.__file__)",
        ],
        cwd=where,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert where_from.startswith(str(venv)), where_from
