"""Reading one TOML table with strict types and errors that name the file, the key and what was
expected (``field.toml: areas[0].units: expected an integer ≥ 1, got -3``).

Types are strict: a bool is not a number; an int is fine where a float is expected. Unknown keys
are refused on entry with the allowed keys and the closest one.
"""

from __future__ import annotations

import difflib
import math
from datetime import UTC, datetime
from typing import Any

from swarmlink.errors import ScenarioError

REQUIRED: Any = object()  # sentinel: the key has no default


def show(value: Any) -> str:
    """A bad value as the user wrote it (TOML spelling for bools and inf)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def bounds(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    parts = [
        f"{op} {v:g}" for op, v in ((">", gt), ("≥", ge), ("<", lt), ("≤", le)) if v is not None
    ]
    return (" " + " and ".join(parts)) if parts else ""


class Table:
    """One TOML table being read: unknown keys refused on entry, values read with strict types."""

    def __init__(self, source: str, path: str, data: Any, allowed: tuple[str, ...]):
        self.source, self.path, self.allowed = source, path, allowed
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {path}: expected a table, got {show(data)}")
        for key in data:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise self.error(key, f"unknown key; {hint}allowed: {', '.join(allowed)}")
        self.data: dict[str, Any] = data

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.where(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = REQUIRED) -> Any:
        if key in self.data:
            return self.data[key]
        if default is REQUIRED:
            raise self.error(key, "required key missing")
        return default

    def instant(self, key: str, default: datetime) -> datetime:
        """A moment in time: a TOML offset date-time (``2026-01-01T00:00:00Z``) or the same as a
        string; one without an offset is refused, since a tlog's stamps are UTC."""
        value = self.raw(key, default)
        if isinstance(value, str):
            try:
                value = datetime.fromisoformat(value)
            except ValueError:
                raise self.error(key, f"expected an ISO 8601 date-time, got {show(value)}") from None
        if not isinstance(value, datetime):
            raise self.error(key, f"expected a date-time such as 2026-01-01T00:00:00Z, got "
                             f"{show(value)}")
        if value.tzinfo is None:
            raise self.error(key, f"{value.isoformat()} has no UTC offset: add Z (UTC) or +HH:MM")
        return value.astimezone(UTC)

    def number(
        self,
        key: str,
        default: Any = REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        allow_inf: bool = False,
    ) -> Any:
        if key not in self.data and default is not REQUIRED:
            return default
        return self.check_number(self.where(key), self.raw(key), gt, ge, lt, le, allow_inf)

    def check_number(
        self,
        where: str,
        value: Any,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        allow_inf: bool = False,
    ) -> float:
        ok = is_number(value) and not math.isnan(value)
        if ok and math.isinf(value):
            ok = allow_inf and value > 0
        if ok:
            ok = not (
                (gt is not None and value <= gt)
                or (ge is not None and value < ge)
                or (lt is not None and value >= lt)
                or (le is not None and value > le)
            )
        if not ok:
            kind = "a number" if allow_inf else "a finite number"
            extra = " (or inf)" if allow_inf else ""
            raise ScenarioError(
                f"{self.source}: {where}: expected {kind}{bounds(gt, ge, lt, le)}{extra}, "
                f"got {show(value)}"
            )
        return float(value)

    def integer(self, key: str, default: Any = REQUIRED, *, ge: int | None = None) -> int:
        value = self.raw(key, default)
        if key not in self.data:
            return int(value)
        if not (isinstance(value, int) and not isinstance(value, bool)) or (
            ge is not None and value < ge
        ):
            raise self.error(
                key, f"expected an integer{bounds(None, ge, None, None)}, got {show(value)}"
            )
        return value

    def string(
        self, key: str, default: Any = REQUIRED, *, choices: tuple[str, ...] | None = None
    ) -> str:
        value = self.raw(key, default)
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, choices, n=1) if isinstance(value, str) else []
            hint = f"; did you mean {str(close[0])!r}?" if close else ""
            raise self.error(key, f"expected one of {', '.join(choices)}, got {show(value)}{hint}")
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {show(value)}")
        return value

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {show(value)}")
        return value

    def pair(self, key: str, default: Any = REQUIRED) -> tuple[float, float]:
        value = self.raw(key, default)
        if key not in self.data:
            return default
        if not (isinstance(value, list) and len(value) == 2):
            raise self.error(key, f"expected [east, north] metres, got {show(value)}")
        x, y = (self.check_number(f"{self.where(key)}[{j}]", v) for j, v in enumerate(value))
        return (x, y)

    def table(self, key: str, allowed: tuple[str, ...], *, required: bool = True) -> Table:
        if key not in self.data and not required:
            return Table(self.source, self.where(key), {}, allowed)
        if key not in self.data:
            raise self.error(key, "required table missing")
        return Table(self.source, self.where(key), self.data[key], allowed)

    def array_of_tables(
        self, key: str, allowed: tuple[str, ...], *, required: bool
    ) -> list[Table]:
        value = self.raw(key, [] if not required else REQUIRED)
        if not isinstance(value, list):
            raise self.error(key, f"expected an array of tables ([[{key}]]), got {show(value)}")
        if required and not value:
            raise self.error(key, f"expected at least one [[{key}]] table")
        return [
            Table(self.source, f"{self.where(key)}[{i}]", v, allowed) for i, v in enumerate(value)
        ]

    def number_table(self, key: str) -> dict[str, float]:
        """A table of str -> number whose keys are not ours to check (passed through)."""
        value = self.raw(key, {})
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table of numbers, got {show(value)}")
        return {
            k: self.check_number(f"{self.where(key)}.{k}", v, allow_inf=True)
            for k, v in value.items()
        }

