"""JAX's persistent compilation cache for the ``fuzzyjax`` program: every program it compiles is
kept on disk, so a later command with the same programs loads them instead of compiling again.

On by default, in ``$XDG_CACHE_HOME/fuzzyjax/jax`` (``~/.cache/fuzzyjax/jax``). The key
``compilation_cache`` of the user's settings file ``$XDG_CONFIG_HOME/fuzzyjax/config.yaml``
(``~/.config/fuzzyjax/config.yaml``) moves it (a folder) or turns it off (``off``), and the
environment variable ``FUZZYJAX_COMPILATION_CACHE`` does the same, before the file. It is a setting
of the machine, not of an experiment: the cache changes no result, so it stays out of the
experiment configs and of every run's identity. A user who sets JAX's own
``JAX_COMPILATION_CACHE_DIR`` keeps JAX's settings. Library use (``import fuzzyjax``) is left as
JAX has it.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "FUZZYJAX_COMPILATION_CACHE"


KEY = "compilation_cache"
OFF = ("off", "0", "false", "no")


def settings_file() -> Path:
    """The user's settings file, ``$XDG_CONFIG_HOME/fuzzyjax/config.yaml``."""
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "fuzzyjax" / "config.yaml"


def _from_settings_file() -> str:
    path = settings_file()
    if not path.exists():
        return ""
    import yaml

    try:
        settings = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from e
    if not isinstance(settings, dict) or set(settings) - {KEY}:
        unknown = sorted(set(settings) - {KEY}) if isinstance(settings, dict) else settings
        raise ValueError(f"{path}: the settings file holds only {KEY!r} (a folder or off), got {unknown!r}")
    value = settings.get(KEY)
    if value is False:  # YAML reads a bare off / no / false as False
        return "off"
    if value is not None and not isinstance(value, str):
        raise ValueError(f"{path}: {KEY}: must be a folder or off, got {value!r}")
    return value or ""


def cache_dir() -> Path | None:
    """The folder the program caches compiled programs in, or ``None`` when it is off."""
    setting = os.environ.get(ENV, "").strip() or _from_settings_file().strip()
    if setting.lower() in OFF:
        return None
    if setting:
        return Path(setting).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fuzzyjax" / "jax"


def enable() -> Path | None:
    """Turn the cache on in :func:`cache_dir` (unless off, or JAX's own variable is set); returns the folder."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    path = cache_dir()
    if path is None:
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", str(path))
    # JAX keeps only programs that took >= 1 s to compile; on the CPU a run compiles hundreds that take
    # less (a small `train` about 200), and together they are most of its start-up
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path
