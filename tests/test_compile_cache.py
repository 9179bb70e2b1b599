"""Where the ``fuzzyjax`` program keeps compiled programs (fuzzyjax.cli.compile_cache); that it
fills the folder is checked by tests/test_fault_injection.py's subprocesses."""

from pathlib import Path

import pytest

from fuzzyjax.cli import compile_cache


@pytest.mark.parametrize(
    "env, want",
    [
        ({"XDG_CACHE_HOME": "/x/cache"}, Path("/x/cache/fuzzyjax/jax")),
        ({"XDG_CACHE_HOME": "/x/cache", compile_cache.ENV: "/y/jax"}, Path("/y/jax")),
        ({compile_cache.ENV: "off"}, None),
        ({compile_cache.ENV: " OFF "}, None),
        ({compile_cache.ENV: "0"}, None),
    ],
)
def test_the_folder_is_the_users_cache_unless_moved_or_off(env, want, monkeypatch, tmp_path):
    for key in ("XDG_CACHE_HOME", compile_cache.ENV):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))  # no settings file
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    assert compile_cache.cache_dir() == want


def test_the_default_without_xdg_is_under_home(monkeypatch, tmp_path):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.delenv("XDG_CONFIG_HOME", raising=False)
    monkeypatch.delenv(compile_cache.ENV, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert compile_cache.cache_dir() == tmp_path / ".cache" / "fuzzyjax" / "jax"


def test_jax_own_setting_is_left_alone(monkeypatch):
    import jax

    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "/somewhere")
    before = jax.config.jax_compilation_cache_dir
    assert compile_cache.enable() is None
    assert jax.config.jax_compilation_cache_dir == before


@pytest.mark.parametrize(
    "text, want",
    [
        ("compilation_cache: /z/jax\n", Path("/z/jax")),
        ("compilation_cache: off\n", None),
        ("compilation_cache: 'off'\n", None),
        ("# nothing set\n", Path("/x/cache/fuzzyjax/jax")),
    ],
)
def test_the_settings_file_moves_or_turns_off_the_cache(text, want, monkeypatch, tmp_path):
    monkeypatch.delenv(compile_cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "/x/cache")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    (tmp_path / "fuzzyjax").mkdir()
    compile_cache.settings_file().write_text(text)
    assert compile_cache.cache_dir() == want
    monkeypatch.setenv(compile_cache.ENV, "/from/env")  # the environment before the file
    assert compile_cache.cache_dir() == Path("/from/env")


@pytest.mark.parametrize(
    "text, message",
    [
        ("compilation_cache: /z\ncache: 1\n", r"holds only 'compilation_cache' .*\['cache'\]"),
        ("compilation_cache: 3\n", "compilation_cache: must be a folder or off, got 3"),
        ("- a list\n", "holds only 'compilation_cache'"),
        ("compilation_cache: [\n", "not valid YAML"),
    ],
)
def test_a_bad_settings_file_is_named(text, message, monkeypatch, tmp_path):
    monkeypatch.delenv(compile_cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    (tmp_path / "fuzzyjax").mkdir()
    compile_cache.settings_file().write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        compile_cache.cache_dir()
    assert str(compile_cache.settings_file()) in str(err.value)
