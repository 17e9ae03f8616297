"""Reading a TOML file for the project's own file formats (seagripd's config, scenario, gains
and calibration files): one error for every way it can fail, naming the file's field."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from seagrip.controllers.errors import ConfigError


def read_toml(path: str | Path, field: str) -> dict[str, Any]:
    """The decoded document at ``path``; :class:`ConfigError` naming ``field`` if it cannot be
    read or is not TOML."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(field, f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(field, f"{path} is not text: {exc.reason}") from None
    return parse_toml(text, path, field)


def parse_toml(text: str, path: str | Path, field: str) -> dict[str, Any]:
    """``text`` (the contents of ``path``) decoded; :class:`ConfigError` naming ``field``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(field, f"{path} is not valid TOML: {exc}") from None
