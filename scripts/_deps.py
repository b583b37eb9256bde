"""The scripts' first import: one line, not a traceback, where the Python that
runs a script lacks the package's dependencies (a shell without the
environment activated, say). Each script starts with

    if __name__ == "__main__":
        import _deps

        _deps.check()

It imports nothing it checks (``importlib.util.find_spec`` only), and puts the
checkout on ``sys.path`` where the package is not installed.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

# The import names of pyproject.toml's dependencies (tests/test_scripts.py
# keeps the two in step).
REQUIRED = {
    "jax": "jax",
    "mujoco": "mujoco",
    "mujoco-mjx": "mujoco.mjx",
    "optax": "optax",
    "numpy": "numpy",
    "matplotlib": "matplotlib",
    "tqdm": "tqdm",
    "pillow": "PIL",
    "scipy": "scipy",
}
CHECKOUT = Path(__file__).resolve().parents[1]


def _found(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # a submodule whose package is missing
        return False


def missing() -> list[str]:
    """The distributions of REQUIRED whose module this Python cannot import."""
    return [dist for dist, module in REQUIRED.items() if not _found(module)]


def check() -> None:
    """Exits with one line on stderr (status 1) where a dependency is missing."""
    if not _found("aicsm_jax"):  # run from a checkout without installing
        sys.path.insert(0, str(CHECKOUT))
    lack = missing()
    if lack:
        script = Path(sys.argv[0]).name
        raise SystemExit(
            f"error: {script} needs aicsm-jax's dependencies, and {sys.executable} "
            f"has no {', '.join(lack)}; activate the environment you installed "
            "aicsm-jax into (source .venv/bin/activate, README.md) or run the "
            f"script with its Python (.venv/bin/python scripts/{script})"
        )
