"""Configuration: TOML files read and checked against settings dataclasses.

Each config section is one frozen dataclass owned by the layer that uses it
(``[piv]`` is :class:`granpiv.piv.settings.PIVSettings`, ``[binarize]`` is
:class:`granpiv.image.settings.BinarizeSettings`, ...).  Its fields are made with
:func:`setting`, which records the default, the valid range (an interval such as
``"[1, 4096]"`` or ``"(0, 1)"``, or a set of choices) and one line of documentation.
From these come the checks (types and ranges, before any work: an integer must be
an integer, each error names the key and its range), the dict schema, the TOML
defaults (``configs/default.toml`` is :func:`render_toml` of the analyze sections)
and the docs.  Nothing here knows what the keys mean.

The older dict schemas (:func:`merge`) remain for the small metadata files.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import re
import textwrap
import tomllib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from granpiv.errors import ConfigError, InputError


class SettingError(ConfigError, InputError):
    """A setting of the wrong type or out of its range (a config error, and a bad argument
    when a settings object is built directly)."""


def read_toml(path: str | Path) -> tuple[dict, str]:
    """Read a TOML file; return ``(data, text)``.  Errors name the file.

    A FIFO, a device (``/dev/zero``) or a file larger than
    :data:`granpiv.io.safe.MAX_CONFIG_BYTES` is refused before it is read (it would be read
    forever, or into memory), for every command that takes a config."""
    from granpiv.io.safe import MAX_CONFIG_BYTES, check_input_file

    p = Path(path)
    if not p.exists():
        raise ConfigError(f"config file not found: {p}")
    try:
        check_input_file(p, what="config", max_bytes=MAX_CONFIG_BYTES)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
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


# --------------------------------------------------------------------------- settings dataclasses


@dataclasses.dataclass(frozen=True)
class Interval:
    """A closed, open or half-open interval of numbers, written as in mathematics."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    @classmethod
    def parse(cls, text: str) -> Interval:
        """``"[1, 4096]"``, ``"(0, 1)"``, ``"[0, inf)"`` -> Interval."""
        t = text.strip()
        if t[0] not in "[(" or t[-1] not in ")]" or "," not in t:
            raise ValueError(f"not an interval: {text!r}")
        lo, hi = (float(v) for v in t[1:-1].split(","))
        return cls(lo, hi, t[0] == "(", t[-1] == ")")

    def __contains__(self, v: float) -> bool:
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        def num(x: float) -> str:
            if math.isinf(x):
                return "inf" if x > 0 else "-inf"
            return str(int(x)) if x == int(x) and abs(x) < 1e10 else f"{x:g}"

        return (
            f"{'(' if self.lo_open else '['}{num(self.lo)}, {num(self.hi)}"
            f"{')' if self.hi_open else ']'}"
        )


def setting(
    default: Any,
    doc: str,
    *,
    range: str | None = None,  # noqa: A002 - the word of the docs
    choices: tuple[str, ...] | None = None,
    items: str | None = None,
    lengths: tuple[int, ...] | None = None,
) -> Any:
    """A field of a settings dataclass.

    Parameters
    ----------
    default : value
        The default (a tuple for a list setting).
    doc : str
        What the key means, with its unit (written into ``configs/default.toml``).
    range : str, optional
        Valid interval of a number, e.g. ``"[1, 4096]"``, ``"(0, 1)"``.
    choices : tuple of str, optional
        Valid values of a string.
    items : str, optional
        Valid interval of each number of a list.
    lengths : tuple of int, optional
        Valid lengths of a list.
    """
    meta = {
        "doc": doc,
        "range": Interval.parse(range) if range else None,
        "choices": tuple(choices) if choices else None,
        "items": Interval.parse(items) if items else None,
        "lengths": tuple(lengths) if lengths else None,
    }
    return dataclasses.field(default=default, metadata=meta)


def _kind(cls: type, f: dataclasses.Field) -> type:
    """The base type of a field: int, float, bool, str or tuple."""
    hint = _type_hints(cls)[f.name]
    return typing.get_origin(hint) or hint


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, evaluated once per class (the string annotations'
    evaluation cost ~1 ms per settings object, paid on every ``piv_pair`` call)."""
    return typing.get_type_hints(cls)


def _describe(kind: type, meta: Mapping) -> str:
    """How a valid value looks, for messages and the TOML comments."""
    if meta["choices"]:
        return "one of " + ", ".join(f'"{c}"' for c in meta["choices"])
    if kind is bool:
        return "true or false"
    if kind is tuple:
        n = meta["lengths"]
        if not n:
            size = " of numbers"
        elif len(n) > 2 and n == tuple(range(n[0], n[-1] + 1)):
            size = f" of {n[0]} to {n[-1]} numbers"
        else:
            size = f" of {' or '.join(str(k) for k in n)} numbers"
        return f"a list{size}" + (f" each in {meta['items']}" if meta["items"] else "")
    what = {int: "a whole number", float: "a number", str: "a string"}[kind]
    return what + (f" in {meta['range']}" if meta["range"] else "")


def _checked(key: str, kind: type, meta: Mapping, value: Any) -> Any:
    """``value`` checked against the field's type and range; raises SettingError."""

    def bad() -> SettingError:
        return SettingError(f"config key '{key}' must be {_describe(kind, meta)}, got {value!r}")

    if kind is bool or kind is str:
        if not isinstance(value, kind) or (meta["choices"] and value not in meta["choices"]):
            raise bad()
        return value
    if kind is tuple:
        if not isinstance(value, list | tuple):
            raise bad()
        if meta["lengths"] is not None and len(value) not in meta["lengths"]:
            raise bad()
        if meta["items"] is not None:
            for v in value:
                if not _is_number(v) or not math.isfinite(v) or v not in meta["items"]:
                    raise bad()
        return tuple(value)
    if not _is_number(value) or (kind is int and not _is_integer(value)):
        raise bad()
    if not math.isfinite(value):
        raise SettingError(
            f"config key '{key}' must be finite ({_describe(kind, meta)}), got {value!r}"
        )
    if meta["range"] is not None and value not in meta["range"]:
        raise bad()
    return float(value) if kind is float else int(value)


def _is_number(v: Any) -> bool:
    import numbers

    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _is_integer(v: Any) -> bool:
    import numbers

    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def check_fields(obj: Any, section: str | None = None) -> None:
    """Check every field of a settings dataclass (call it from ``__post_init__``).

    Numbers are normalised in place (an int given for a float becomes a float; a list
    becomes a tuple).  ``section`` (default: the class's ``SECTION``) prefixes the key in
    messages.
    """
    section = getattr(type(obj), "SECTION", type(obj).__name__) if section is None else section
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{section}.{f.name}" if section else f.name
        new = _checked(key, _kind(type(obj), f), f.metadata, value)
        if new is not value:
            object.__setattr__(obj, f.name, new)


def settings_from(cls: type, data: Mapping[str, Any] | None, section: str | None = None) -> Any:
    """An instance of the settings dataclass ``cls`` from a config table (missing keys take
    their defaults).  Unknown keys are errors naming the closest valid one."""
    section = cls.SECTION if section is None else section
    data = dict(data or {})
    names = [f.name for f in dataclasses.fields(cls)]
    dot = f"{section}." if section else ""
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
            hint = f" (did you mean '{dot}{close[0]}'?)" if close else ""
            valid = ", ".join(sorted(names))
            raise ConfigError(f"unknown config key '{dot}{key}'{hint}; valid here: {valid}")
    return cls(**data)


def as_table(obj: Any) -> dict[str, Any]:
    """A settings object as a config table (tuples as lists, as TOML and JSON have them)."""

    def plain(v):
        return [plain(x) for x in v] if isinstance(v, tuple | list) else v

    return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def sections_from(sections: Mapping[str, type], data: Mapping[str, Any] | None) -> dict[str, Any]:
    """Every section of a config: ``{name: settings object}``; unknown sections are errors."""
    data = dict(data or {})
    for name in data:
        if name not in sections:
            close = difflib.get_close_matches(name, list(sections), n=1, cutoff=0.5)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(
                f"unknown config section '[{name}]'{hint}; valid: {', '.join(sections)}"
            )
        if not isinstance(data[name], Mapping):
            raise ConfigError(f"config key '{name}' must be a section [{name}]")
    return {name: settings_from(cls, data.get(name), name) for name, cls in sections.items()}


def schema_of(sections: Mapping[str, type]) -> dict[str, dict[str, Any]]:
    """The defaults of every section as a nested dict (the form :func:`merge` takes)."""
    return {name: as_table(cls()) for name, cls in sections.items()}


def deep_update(base: Mapping[str, Any], over: Mapping[str, Any] | None) -> dict[str, Any]:
    """``base`` with the tables of ``over`` laid over it, key by key (neither is changed)."""
    out = copy.deepcopy(dict(base))
    for key, value in (over or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_update(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def render_toml(sections: Mapping[str, type], header: str = "") -> str:
    """The TOML file of every section's defaults, each key commented with its meaning and
    valid values (``configs/default.toml`` is this text for the analyze sections)."""
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    for name, cls in sections.items():
        title = (cls.__doc__ or "").strip().splitlines()[0]
        lines += ["", f"[{name}]".ljust(25) + f"# {title}"]
        for f in dataclasses.fields(cls):
            left = f"{f.name} = {_toml_value(f.default)}"
            text = f"{f.metadata['doc']}; {_describe(_kind(cls, f), f.metadata)}"
            pad = max(25, len(left) + 1)
            width = max(100 - pad - 2, 40)
            # an interval's ", " is not a place to break the line
            text = re.sub(r"([\[(][^\])]*?), ", "\\1\0", text)
            wrapped = [w.replace("\0", ", ") for w in textwrap.wrap(text, width)] or [""]
            lines.append(left.ljust(pad) + "# " + wrapped[0])
            lines += [" " * pad + "# " + w for w in wrapped[1:]]
    return "\n".join(lines) + "\n"
