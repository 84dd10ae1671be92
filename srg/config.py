"""Typed configuration from TOML: dataclasses validated on load.

`from_table(cls, table, where)` builds a (nested) dataclass from a TOML table: every key must
be a field, every field without a default must be present, every value must have the field's
type (an int is accepted for a float; a `tuple[str, ...]` field takes an array of strings, a
`dict[str, int]` field a table of integers). Errors name the file, the section and the key, and list
the valid keys.
"""

from __future__ import annotations

import tomllib
from dataclasses import MISSING, fields, is_dataclass
from pathlib import Path
from typing import get_args, get_origin, get_type_hints


class ConfigError(ValueError):
    pass


def read_toml(path: Path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start}); TOML files are UTF-8") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: no such file") from e


def from_table(cls, table: dict, where: str):
    hints = get_type_hints(cls)
    defaults = {f.name for f in fields(cls) if f.default is not MISSING or f.default_factory is not MISSING}
    unknown = set(table) - set(hints)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys: {sorted(hints)}")
    missing = [k for k in hints if k not in table and k not in defaults]
    if missing:
        raise ConfigError(f"{where}: missing key(s) {missing}")
    values = {}
    for name, typ in hints.items():
        if name not in table:
            continue
        v = table[name]
        if is_dataclass(typ):
            if not isinstance(v, dict):
                raise ConfigError(f"{where}: [{name}] must be a table")
            values[name] = from_table(typ, v, f"{where} [{name}]")
            continue
        if get_origin(typ) is tuple:
            item = get_args(typ)[0]
            if not isinstance(v, list) or not all(isinstance(x, item) for x in v):
                raise ConfigError(f"{where}: key {name!r} must be an array of {item.__name__}, got {v!r}")
            values[name] = tuple(v)
            continue
        if get_origin(typ) is dict:
            key_type, value_type = get_args(typ)
            if not isinstance(v, dict) or not all(isinstance(k, key_type) and isinstance(x, value_type)
                                                  and not isinstance(x, bool) for k, x in v.items()):
                raise ConfigError(f"{where}: key {name!r} must be a table of {value_type.__name__} values, got {v!r}")
            values[name] = dict(v)
            continue
        if typ is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, typ) or (isinstance(v, bool) and typ is not bool):
            raise ConfigError(f"{where}: key {name!r} must be {typ.__name__}, got {type(v).__name__} {v!r}")
        values[name] = v
    return cls(**values)
