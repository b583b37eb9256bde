"""aicsm_jax._cache: where the compiled programs go, and a cache that cannot be
made never stops a run. (That a second process reads them: tests/test_cli.py.)"""

from pathlib import Path

import jax

from aicsm_jax import _cache


def test_the_folder_follows_the_environment_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv(_cache.ENV_VAR, str(tmp_path / "mine"))
    assert _cache.default_cache_dir() == tmp_path / "mine"
    monkeypatch.setenv(_cache.ENV_VAR, "")  # empty: as if unset
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.default_cache_dir() == tmp_path / "xdg" / "aicsm_jax" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    want = Path.home() / ".cache" / "aicsm_jax" / "xla"
    assert _cache.default_cache_dir() == want


def test_enabling_makes_the_folder_and_sets_jax(monkeypatch, tmp_path):
    seen = {}
    monkeypatch.setattr(jax.config, "update", lambda k, v: seen.__setitem__(k, v))
    folder = _cache.enable_compilation_cache(tmp_path / "a" / "b", 0.5)
    assert folder == tmp_path / "a" / "b" and folder.is_dir()
    assert seen == {
        "jax_compilation_cache_dir": str(folder),
        "jax_persistent_cache_min_compile_time_secs": 0.5,
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }


def test_a_cache_that_cannot_be_made_is_a_warning(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(jax.config, "update", lambda k, v: None)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    _cache.compile_cache(blocker / "xla")
    assert capsys.readouterr().err.startswith("warning: no compilation cache (")
