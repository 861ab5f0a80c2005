"""Typed, validated configuration sections.

A section is a frozen dataclass deriving from :class:`Section`; each field is declared with
:func:`setting`, which records its bounds. Validation runs in ``__post_init__``, so a section
built in code is checked exactly like one loaded from TOML. :func:`from_table` turns a parsed
TOML table into a section, refusing unknown keys and wrong types, and fills absent keys from a
base instance (the defaults) so that user files may be partial.

It lives in ``beesight.config``, below every stage (config <- vision <- control <- companion
<- sitl), so that any stage's configuration can use it without importing another stage (and
``import beesight.control.shaping`` does not load OpenCV).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from beesight.config.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parent
"""The ``beesight.config`` package folder: defaults, models, worlds, missions (package data)."""

S = TypeVar("S", bound="Section")


def read_toml(path: Path) -> dict:
    """Parsed TOML of ``path``; a missing or malformed file is a ConfigError naming it."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("file not found", source=str(path)) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, not a TOML file", source=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", source=str(path)) from None


def setting(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    length: int | None = None,
    help: str = "",
) -> Any:
    """A section field with bounds; bounds apply to a number or to each item of a tuple."""
    meta = {"ge": ge, "gt": gt, "le": le, "lt": lt, "length": length, "help": help}
    return dataclasses.field(default=default, metadata=meta)


def _bounds_text(meta: Mapping[str, Any]) -> str:
    parts = []
    for key, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]}")
    return " and ".join(parts)


def _check_number(value: float, meta: Mapping[str, Any], key: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"must be a finite number; got {value}", key=key)
    ok = (
        (meta.get("ge") is None or value >= meta["ge"])
        and (meta.get("gt") is None or value > meta["gt"])
        and (meta.get("le") is None or value <= meta["le"])
        and (meta.get("lt") is None or value < meta["lt"])
    )
    if not ok:
        raise ConfigError(f"must be {_bounds_text(meta)}; got {value!r}", key=key)


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        return f"a list of {_type_name(get_args(tp)[0])}"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """``value`` as type ``tp``, or a ConfigError saying what is allowed."""
    origin = get_origin(tp)
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"must be {_type_name(tp)}; got {value!r}", key=key)
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], key)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"must be {_type_name(tp)}; got {value!r}", key=key)
        item_tp = get_args(tp)[0]
        return tuple(_coerce(v, item_tp, key) for v in value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false; got {value!r}", key=key)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"must be an integer; got {value!r}", key=key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"must be a number; got {value!r}", key=key)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"must be a string; got {value!r}", key=key)
        return value
    raise ConfigError(f"unsupported setting type {tp!r}", key=key)


@dataclasses.dataclass(frozen=True)
class Section:
    """Base of every configuration section; validates its fields on construction."""

    def __post_init__(self) -> None:
        hints = get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            tp = hints[f.name]
            if isinstance(tp, type) and issubclass(tp, Section):
                if not isinstance(value, tp):
                    raise ConfigError(f"must be a {tp.__name__} section", key=f.name)
                continue
            value = _coerce(value, tp, f.name)
            object.__setattr__(self, f.name, value)
            meta = f.metadata
            if meta.get("length") is not None and len(value) != meta["length"]:
                raise ConfigError(f"must have {meta['length']} items; got {len(value)}", key=f.name)
            items = value if isinstance(value, tuple) else (value,)
            for item in items:
                if isinstance(item, int | float) and not isinstance(item, bool):
                    _check_number(item, meta, f.name)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; override and raise ConfigError(key=field name)."""


def from_table(
    cls: type[S],
    table: Mapping[str, Any],
    *,
    source: str,
    prefix: str = "",
    base: S | None = None,
    ignore: tuple[str, ...] = (),
) -> S:
    """Build section ``cls`` from a parsed TOML ``table``.

    Keys absent from ``table`` take their value from ``base`` (or the field default). Errors
    name ``source`` and the full dotted key under ``prefix``. Top-level keys in ``ignore``
    belong to another schema sharing the file and are skipped.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"must be a table; got {table!r}", key=prefix, source=source)
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields and key not in ignore:
            allowed = ", ".join(sorted(fields))
            where = f"{prefix}.{key}" if prefix else key
            raise ConfigError(f"unknown key; allowed here: {allowed}", key=where, source=source)
    values: dict[str, Any] = {}
    for name in fields:
        tp = hints[name]
        inherited = getattr(base, name) if base is not None else None
        sub = f"{prefix}.{name}" if prefix else name
        if isinstance(tp, type) and issubclass(tp, Section):
            sub_base = inherited if inherited is not None else tp()
            values[name] = from_table(
                tp, table.get(name, {}), source=source, prefix=sub, base=sub_base
            )
        elif name in table:
            try:
                values[name] = _coerce(table[name], tp, name)
            except ConfigError as exc:
                raise exc.located(source=source, prefix=prefix) from None
        elif base is not None:
            values[name] = inherited
    try:
        return cls(**values)
    except ConfigError as exc:
        raise exc.located(source=source, prefix=prefix) from None
