"""Typed, validated reading of TOML configuration.

Config files are untrusted input (a clinician edits them on the SD card's FAT partition):
every value is checked for type and range, and a bad value raises ``ConfigError`` naming the
dotted key, so the command line can print one clear line instead of a traceback.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""

    def __init__(self, key: str, message: str, source: str | None = None) -> None:
        self.key = key
        self.source = source
        self.detail = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key}: {message}")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; syntax errors become ConfigError with the parser's line number."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("(file)", "file not found", str(p)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("(syntax)", str(exc), str(p)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError("(file)", f"not UTF-8 text (byte {exc.start})", str(p)) from None
    except OSError as exc:
        raise ConfigError("(file)", f"cannot read: {exc.strerror}", str(p)) from None


class Section:
    """A view of one TOML table that knows its dotted path, for precise error messages.

    Unknown keys are an error too: a typo such as ``max_velocity_deg_S`` must not silently
    fall back to a default on a device that moves someone's legs.
    """

    def __init__(self, data: Mapping[str, Any] | None, path: str, source: str | None = None):
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(path, "must be a table", source)
        self._data = dict(data)
        self.path = path
        self.source = source
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, message: str) -> ConfigError:
        return ConfigError(self.key(name), message, self.source)

    def has(self, name: str) -> bool:
        return name in self._data

    def raw(self, name: str, default: Any = None) -> Any:
        self._used.add(name)
        return self._data.get(name, default)

    def section(self, name: str) -> Section:
        self._used.add(name)
        return Section(self._data.get(name), self.key(name), self.source)

    def sections(self) -> dict[str, Section]:
        """All sub-tables, for user-named tables such as trajectory profiles."""
        out = {}
        for name, value in self._data.items():
            self._used.add(name)
            out[name] = Section(value, self.key(name), self.source)
        return out

    def raw_items(self) -> dict[str, Any]:
        """All keys with their unchecked values, for user-named keys (a prompt list's
        outcomes); the caller validates each."""
        self._used.update(self._data)
        return dict(self._data)

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        min_value: float | None = None,
        max_value: float | None = None,
        exclusive_min: bool = False,
    ) -> float:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required number is missing")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, "must be finite")
        if min_value is not None:
            if exclusive_min and value <= min_value:
                raise self.error(name, f"must be > {min_value:g}, got {value:g}")
            if not exclusive_min and value < min_value:
                raise self.error(name, f"must be >= {min_value:g}, got {value:g}")
        if max_value is not None and value > max_value:
            raise self.error(name, f"must be <= {max_value:g}, got {value:g}")
        return value

    def positive(self, name: str, default: float | None = None, *,
                 max_value: float | None = None) -> float:
        """A number > 0 (periods, gains, limits)."""
        return self.number(name, default, min_value=0.0, exclusive_min=True,
                           max_value=max_value)

    def integer(
        self, name: str, default: int | None = None, *, min_value: int | None = None,
        max_value: int | None = None,
    ) -> int:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required integer is missing")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {type(value).__name__}")
        if min_value is not None and value < min_value:
            raise self.error(name, f"must be >= {min_value}, got {value}")
        if max_value is not None and value > max_value:
            raise self.error(name, f"must be <= {max_value}, got {value}")
        return value

    def string(self, name: str, default: str | None = None, *, choices: tuple[str, ...] = ()
               ) -> str:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required string is missing")
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {type(value).__name__}")
        if choices and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def boolean(self, name: str, default: bool | None = None) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, "must be true or false")
        return value

    def numbers(self, name: str, default: list[float] | None = None, *, length: int | None = None,
                min_length: int = 0) -> list[float]:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required list of numbers is missing")
        if not isinstance(value, list):
            raise self.error(name, "must be a list of numbers")
        out: list[float] = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(
                float(item)
            ):
                raise self.error(f"{name}[{i}]", "must be a finite number")
            out.append(float(item))
        if length is not None and len(out) != length:
            raise self.error(name, f"must have {length} entries, got {len(out)}")
        if len(out) < min_length:
            raise self.error(name, f"must have at least {min_length} entries, got {len(out)}")
        return out

    def reject_unknown(self) -> None:
        """Call after reading a table: any key nobody asked for is a typo or a stale option."""
        unknown = sorted(set(self._data) - self._used)
        if unknown:
            raise self.error(unknown[0], "unknown key (typo?)")
