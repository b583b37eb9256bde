"""aicsm_jax.machine: memory bounds checked before work, and the device record."""

from types import SimpleNamespace

import jax
import pytest

from aicsm_jax import machine


def test_gb_says_small_amounts_as_less_than_a_hundredth():
    assert machine.gb(2.5e9) == "2.5 GB"
    assert machine.gb(1e7) == "0.01 GB"
    assert machine.gb(9e6) == "< 0.01 GB"


def test_check_fits_refuses_more_than_is_available_in_one_sentence(monkeypatch):
    monkeypatch.setattr(machine, "available_bytes", lambda: int(1e9))
    machine.check_fits(1e9, "a thing", "do less")  # exactly what there is
    with pytest.raises(MemoryError) as e:
        machine.check_fits(3e9, "--frames 9", "use fewer --frames")
    msg = str(e.value)
    assert msg.startswith("--frames 9 needs at least 3 GB but 1 GB are available")
    assert msg.endswith(": use fewer --frames") and "\n" not in msg
    monkeypatch.setattr(machine, "available_bytes", lambda: None)
    machine.check_fits(1e30, "anything", "-")  # unknown: never refused


def test_rollout_bytes_count_control_steps_and_parameters():
    task = SimpleNamespace(n_control=100, n_params=5)
    assert machine.rollout_bytes(task, 3) == 3 * (100 * machine.STEP_BYTES + 20)
    assert machine.rollout_bytes(SimpleNamespace(n_params=2), 4) == 32


def test_check_rollout_refuses_a_loop_longer_than_int32(monkeypatch):
    monkeypatch.setattr(machine, "available_bytes", lambda: None)
    machine.check_rollout(SimpleNamespace(n_control=2**31 - 1, n_params=1))
    task = SimpleNamespace(name="toy", n_control=2**31, n_params=1)
    with pytest.raises(MemoryError, match="toy has 2147483648 control steps"):
        machine.check_rollout(task)
    monkeypatch.setattr(machine, "available_bytes", lambda: 10**6)
    with pytest.raises(MemoryError, match="8 rollout.s. of 10000 control steps"):
        machine.check_rollout(SimpleNamespace(n_control=10_000, n_params=1), 8)


def test_the_cpu_reports_the_hosts_memory_and_its_devices():
    have = machine.available_bytes()
    assert have is None or have > 0
    info = machine.device_info()
    assert info["backend"] == jax.default_backend()
    assert info["n_devices"] == len(info["devices"]) == len(jax.local_devices())
    v = machine.versions()
    assert v["jax"] == jax.__version__
