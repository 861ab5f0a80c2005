"""Configuration back to TOML: what ``beesight config show`` prints, and what ``read_toml``
reads back to the same values (a round trip the tests check)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

from beesight.config.schema import Section


def section_table(section: Section) -> dict[str, Any]:
    """``section`` as nested plain tables (tuples as lists); unset (None) values left out,
    since TOML has no null."""
    table: dict[str, Any] = {}
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        if isinstance(value, Section):
            table[f.name] = section_table(value)
        elif value is not None:
            table[f.name] = list(value) if isinstance(value, tuple) else value
    return table


def merge_tables(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over``'s keys on ``base``'s, tables merged key by key (as a user file overlays the
    defaults), any other value replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_tables(out[key], value)
        else:
            out[key] = value
    return out


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def dump_toml(table: Mapping[str, Any], prefix: str = "") -> str:
    """``table`` as TOML text: a table's plain keys first, then its sub-tables as
    ``[dotted.headers]``."""
    plain = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    subs = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    lines = [f"[{prefix}]"] if prefix and (plain or not subs) else []
    lines += [f"{k} = {_value(v)}" for k, v in plain.items()]
    text = "\n".join(lines) + ("\n" if lines else "")
    for key, sub in subs.items():
        text += ("\n" if text else "") + dump_toml(sub, f"{prefix}.{key}" if prefix else key)
    return text
