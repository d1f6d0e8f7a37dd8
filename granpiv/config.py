"""Configuration files: TOML read, checked against a schema of defaults.

A schema is a nested dict whose leaves are the default values; the type of
each default is the type a value must have (an int is accepted where a float
is expected, and a list default accepts any list).  Unknown keys and bad values
raise :class:`~granpiv.errors.ConfigError` naming the key and, for a misspelt
key, the closest valid one.  Nothing here knows what the keys mean: each
subsystem owns its schema.
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from granpiv.errors import ConfigError


def read_toml(path: str | Path) -> tuple[dict, str]:
    """Read a TOML file; return ``(data, text)``.  Errors name the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {p}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return data, text


def _check_value(key: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}' must be true or false, got {value!r}")
        return value
    if isinstance(default, float) or (isinstance(default, int) and isinstance(value, float)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"config key '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"config key '{key}' must be finite, got {value!r}")
        return float(value) if isinstance(default, float) else value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{key}' must be a whole number, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}' must be a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list):
            raise ConfigError(f"config key '{key}' must be a list, got {value!r}")
        for item in value:
            if isinstance(item, float) and not math.isfinite(item):
                raise ConfigError(f"config key '{key}' must hold finite numbers, got {value!r}")
        return value
    # default None: any value is accepted (the owner checks it)
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"config key '{key}' must be finite, got {value!r}")
    return value


def merge(schema: Mapping[str, Any], data: Mapping[str, Any], prefix: str = "") -> dict:
    """Return ``schema`` with the values of ``data`` laid over it, checked.

    Parameters
    ----------
    schema : mapping
        Nested dict of defaults.  A sub-dict is a section.
    data : mapping
        What the user gave (e.g. from :func:`read_toml`).
    prefix : str
        Dotted prefix used in messages.
    """
    out = copy.deepcopy(dict(schema))
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in schema:
            close = difflib.get_close_matches(key, list(schema), n=1, cutoff=0.5)
            hint = f" (did you mean '{prefix}{close[0]}'?)" if close else ""
            valid = ", ".join(sorted(schema))
            raise ConfigError(f"unknown config key '{dotted}'{hint}; valid here: {valid}")
        default = schema[key]
        if isinstance(default, Mapping):
            if not isinstance(value, Mapping):
                raise ConfigError(f"config key '{dotted}' must be a section [{dotted}]")
            out[key] = merge(default, value, prefix=f"{dotted}.")
        else:
            out[key] = _check_value(dotted, value, default)
    return out
