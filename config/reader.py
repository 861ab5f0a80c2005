"""Typed access to a parsed TOML table for hand-written file formats (world files): every
error names the file and the dotted key, and says what is allowed."""

from __future__ import annotations

import math
from typing import Any

from beesight.config.errors import ConfigError


class TableReader:
    """Typed access to one TOML table, every error naming the file and the dotted key."""

    def __init__(self, table: Any, key: str, source: str, allowed: set[str]) -> None:
        if not isinstance(table, dict):
            raise ConfigError(f"must be a table; got {table!r}", key=key, source=source)
        for k in table:
            if k not in allowed:
                raise ConfigError(
                    f"unknown key; allowed here: {', '.join(sorted(allowed))}",
                    key=self._join(key, k),
                    source=source,
                )
        self.table, self.key, self.source = table, key, source

    @staticmethod
    def _join(key: str, k: str) -> str:
        return f"{key}.{k}" if key else k

    def error(self, k: str, reason: str) -> ConfigError:
        return ConfigError(reason, key=self._join(self.key, k), source=self.source)

    def has(self, k: str) -> bool:
        return k in self.table

    def raw(self, k: str, default: Any = ...) -> Any:
        if k not in self.table:
            if default is ...:
                raise self.error(k, "missing")
            return default
        return self.table[k]

    def number(
        self,
        k: str,
        default: Any = ...,
        *,
        ge: float | None = None,
        gt: float | None = None,
        le: float | None = None,
    ) -> float:
        v = self.raw(k, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(k, f"must be a finite number; got {v!r}")
        bad = (
            (ge is not None and v < ge)
            or (gt is not None and v <= gt)
            or (le is not None and v > le)
        )
        if bad:
            rng = " and ".join(
                s
                for s in (
                    f">= {ge}" if ge is not None else "",
                    f"> {gt}" if gt is not None else "",
                    f"<= {le}" if le is not None else "",
                )
                if s
            )
            raise self.error(k, f"must be {rng}; got {v!r}")
        return float(v)

    def integer(self, k: str, default: Any = ...) -> int:
        v = self.raw(k, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(k, f"must be an integer; got {v!r}")
        return v

    def string(self, k: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(k, default)
        if not isinstance(v, str):
            raise self.error(k, f"must be a string; got {v!r}")
        if choices is not None and v not in choices:
            raise self.error(k, f"must be one of {', '.join(choices)}; got {v!r}")
        return v

    def vector(
        self,
        k: str,
        n: int,
        default: Any = ...,
        *,
        ge: float | None = None,
        gt: float | None = None,
    ) -> tuple[float, ...]:
        v = self.raw(k, default)
        ok = (
            isinstance(v, list | tuple)
            and len(v) == n
            and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
        )
        if not ok:
            raise self.error(k, f"must be a list of {n} finite numbers; got {v!r}")
        if ge is not None and any(x < ge for x in v):
            raise self.error(k, f"every item must be >= {ge}; got {v!r}")
        if gt is not None and any(x <= gt for x in v):
            raise self.error(k, f"every item must be > {gt} (no negative or zero sizes); got {v!r}")
        return tuple(float(x) for x in v)

    def sub(self, k: str, allowed: set[str]) -> TableReader:
        return TableReader(self.table[k], self._join(self.key, k), self.source, allowed)
