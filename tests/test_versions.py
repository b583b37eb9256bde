"""Installed versions: mujoco and mujoco-mjx must be one release."""

from importlib import metadata

import pytest

from aicsm_jax import tasks


def _versions(monkeypatch, mujoco: str, mjx: str) -> None:
    found = {"mujoco": mujoco, "mujoco-mjx": mjx}
    monkeypatch.setattr(tasks.metadata, "version", lambda name: found[name])


def test_installed_mujoco_and_mjx_are_a_pair():
    assert metadata.version("mujoco") == metadata.version("mujoco-mjx")
    tasks._check_mujoco_pair()


def test_a_mismatched_pair_is_refused_with_the_fix(monkeypatch):
    monkeypatch.delenv("AICSM_JAX_ALLOW_MUJOCO_MISMATCH", raising=False)
    _versions(monkeypatch, "4.0.1", "3.17.0")
    with pytest.raises(ImportError) as err:
        tasks._check_mujoco_pair()
    msg = str(err.value)
    assert "mujoco 4.0.1 and mujoco-mjx 3.17.0" in msg
    assert 'pip install "mujoco==3.17.0" "mujoco-mjx==3.17.0"' in msg


def test_a_matching_pair_and_the_opt_out_pass(monkeypatch):
    _versions(monkeypatch, "3.17.0", "3.17.0")
    tasks._check_mujoco_pair()
    _versions(monkeypatch, "4.0.1", "3.17.0")
    monkeypatch.setenv("AICSM_JAX_ALLOW_MUJOCO_MISMATCH", "1")
    tasks._check_mujoco_pair()
