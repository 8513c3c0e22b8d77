"""The run configuration: a TOML file, then command-line overrides, into frozen dataclasses.

Loaded once in cli.main and passed down. The sections and their keys are the dataclasses of
parcelorient.config_sections, each key's default and meaning in its field's metadata
(parcelorient.config_keys); this module reads a file by that metadata, refusing every key the
dataclasses do not declare. DEFAULT_TOML (`parcelorient config` prints it) and docs/CONFIG.md
are made from the same metadata (parcelorient.config_doc).
"""

from __future__ import annotations

import enum
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from parcelorient.config_doc import config_toml
from parcelorient.config_keys import ConfigError, Key, entry_name, key_fields, section_fields, toml_name
from parcelorient.config_sections import CameraConfig, Config, parse_method
from parcelorient.types import View

__all__ = ["DEFAULT_TOML", "CameraConfig", "Config", "ConfigError", "config_from_dict", "load_config",
           "parse_method", "update_camera", "write_pose", "write_roi"]

DEFAULT_TOML = config_toml()


def _typed(key: str, value: Any, default: Any) -> Any:
    """Check a TOML value against the type of its default: lists become tuples, names become enums,
    a string for a path a Path ("": None)."""
    if isinstance(default, enum.Enum):
        by_name = {m.value.lower(): m for m in type(default)}
        if isinstance(value, str) and value.lower() in by_name:
            return by_name[value.lower()]
        allowed = " or ".join(m.value for m in type(default) if m.value != "None")
        raise ConfigError(f"{key} = {value!r} must be {allowed}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be true or false")
        return value
    if isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be an integer")
        return value
    if isinstance(default, float):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be a number")
        return float(value)
    if isinstance(default, (str, Path)):
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} must be a string")
        return value if isinstance(default, str) else Path(value) if value else None
    if isinstance(default, tuple):
        if not isinstance(value, list):
            raise ConfigError(f"{key} = {value!r} must be a list")
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    return value


def _value(spec: Key, key: str, value: Any, default: Any) -> Any:
    """One key's value from the file, checked, in its field's unit."""
    v = spec.parse(key, value) if spec.parse else _typed(key, value, spec.in_file(default))
    if spec.check and not spec.check[0](v):
        raise ConfigError(f"{key} = {v} must be {spec.check[1]}")
    return spec.in_field(v)


def _table(name: str, values: Any, base: Any) -> Any:
    """A section's table over its defaults `base`, by the key fields of base's dataclass."""
    if not isinstance(values, dict):
        raise ConfigError(f"[{name}] must be a table")
    keys = {toml_name(f): (f, spec) for f, spec in key_fields(type(base)) if not spec.entries}
    entries = {entry_name(m): (f, spec, m) for f, spec in key_fields(type(base)) if spec.entries
               for m in getattr(base, f.name)}
    changes: dict[str, Any] = {}
    for k, v in values.items():
        if k in keys:
            f, spec = keys[k]
            changes[f.name] = _value(spec, f"{name}.{k}", v, getattr(base, f.name))
        elif k in entries:
            f, spec, member = entries[k]
            mapping = changes.get(f.name, getattr(base, f.name))
            changes[f.name] = {**mapping, member: _value(spec, f"{name}.{k}", v, mapping[member])}
        else:
            raise ConfigError(f"unknown key {name}.{k}; known: {', '.join([*sorted(keys), *entries])}")
    try:
        return replace(base, **changes)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        # as before: "angle_types: angle ranges overlap ...", "[detect]: detect.scale = 0 must be 1 to 8"
        raise ConfigError(f"{name}: {e}" if entries else f"[{name}]: {e}") from None


def _tables(name: str, values: Any, base: dict, each: str) -> dict:
    """A section of one table per enum member ([cameras.top], [cameras.side]) over its defaults."""
    tables = [f"{name}.{m.value}" for m in base]
    if not isinstance(values, dict):
        raise ConfigError(f"[{name}] must hold {' and '.join(f'[{t}]' for t in tables)}")
    members = {m.value: m for m in base}
    result = dict(base)
    for sub, v in values.items():
        if sub not in members:
            raise ConfigError(f"unknown {each} {name}.{sub}; use {' and '.join(tables)}")
        result[members[sub]] = _table(f"{name}.{sub}", v, base[members[sub]])
    return result


def config_from_dict(data: dict, path: Path | None = None) -> Config:
    """Validate parsed TOML into a Config; every unknown key or bad value raises ConfigError."""
    base = Config()
    keys = {toml_name(f): (f, spec) for f, spec in key_fields(Config)}
    sections = {f.name: spec for f, spec in section_fields(Config)}
    changes: dict[str, Any] = {"config_path": path}
    for name, value in dict(data).items():
        if name in keys:
            f, spec = keys[name]
            changes[f.name] = _value(spec, name, value, getattr(base, f.name))
        elif name in sections:
            default = getattr(base, name)
            changes[name] = (_tables(name, value, default, sections[name].each) if isinstance(default, dict)
                             else _table(name, value, default))
        else:
            raise ConfigError(f"unknown key {name!r}; see `parcelorient config` for every key")
    return replace(base, **changes)


def load_config(path: str | Path | None) -> Config:
    """The defaults, or a TOML config file laid over them."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {p} not found; `parcelorient config > {p.name}` writes one with every key"
                          ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read config file {p}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config file {p} is not valid TOML: {e}") from None
    return config_from_dict(data, p)


def write_pose(path: Path, view: View, eye_mm, rotation, intrinsics: tuple[float, ...] | None = None) -> None:
    """Set a camera's pose (and intrinsics, for recordings) in a config file, keeping the rest of
    the file and its comments as they are; the file is created if missing."""
    # full precision (a float's repr reads back to the same float): a rounded rotation is no longer quite one
    values = {"eye_mm": [float(c) for c in eye_mm], "target_mm": [],
              "rotation": [[float(c) for c in row] for row in np.asarray(rotation)]}
    if intrinsics is not None:
        values["intrinsics"] = [float(c) for c in intrinsics]
    update_camera(path, view, values)


def write_roi(path: Path, view: View, roi_uv) -> None:
    """Set a camera's region of interest ([[u, v], ...] pixels, [] for none) in a config file, as
    write_pose does."""
    update_camera(path, view, {"roi": [[round(float(u), 1), round(float(v), 1)] for u, v in roi_uv]})


def update_camera(path: Path, view: View, values: dict[str, Any]) -> None:
    """Set keys of [cameras.<view>] in a config file, keeping the rest of the file and its comments
    as they are (the file is created if missing); a file that would not load is never written."""
    import tomlkit

    try:
        doc = tomlkit.parse(path.read_text(encoding="utf-8")) if path.exists() else tomlkit.document()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read config file {path}: {e}") from None
    except tomlkit.exceptions.ParseError as e:
        raise ConfigError(f"config file {path} is not valid TOML: {e}") from None
    cameras = doc.setdefault("cameras", tomlkit.table(is_super_table=True))
    camera = cameras.setdefault(view.value, tomlkit.table())
    for key, value in values.items():
        camera[key] = value
    config_from_dict(tomlkit.loads(tomlkit.dumps(doc)).unwrap(), path)
    try:
        path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"cannot write config file {path}: {e.strerror}") from None
