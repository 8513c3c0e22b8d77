"""How a settings dataclass declares its config keys: in `dataclasses.field` metadata.

A key field says what it means (one short line: meaning, unit, allowed values) and, where its
name or unit in the TOML file differs from the field's, those too. Every other field of a section
says that it is not a key, and why. The loader (parcelorient.config), the printed defaults
(`parcelorient config`) and docs/CONFIG.md (parcelorient.config_doc) all read this metadata, so a
key's name, default and meaning are written once, in its field.

    scale: int = key(4, "subsampling of the segmentation grid, 1 (full resolution) to 8")
    belt_speed_mm_s: float = key(0.0, "the belt's speed, m/s", toml="belt_speed_m_s", scale=1000.0)
    face: Face = not_a_key("set per camera: cameras.<view>.face", Face.HORIZONTAL)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import MISSING, Field, dataclass
from typing import Any

METADATA = "parcelorient.config"


class ConfigError(ValueError):
    """A config file or value is wrong; the message names the key and what it must be."""


@dataclass(frozen=True, slots=True)
class Key:
    """A field that is a config key.

    doc: one short line (the printed TOML's comment; docs/CONFIG.md's meaning, `details` added).
    toml: its name in the file, where not the field's. scale: field value = file value x scale
    (e.g. m/s in the file, mm/s in the field). check: (test, what it must be) for the file's value,
    where the dataclass's own check would speak of the field's name and unit. parse: (key, value)
    -> the field's value, raising ConfigError, in place of the check against the default's type.
    entries: the field is a mapping (of enum members) whose entries are the section's keys, named
    by the member's value in lower case, each documented by `doc`.
    """

    doc: str
    details: str = ""
    toml: str = ""
    scale: float = 1.0
    check: tuple[Callable[[Any], bool], str] | None = None
    parse: Callable[[str, Any], Any] | None = None
    entries: bool = False

    def __post_init__(self) -> None:
        if not self.doc.strip() or "\n" in self.doc:
            raise ValueError(f"a config key's doc must be one line, not {self.doc!r}")
        if self.scale <= 0:
            raise ValueError(f"a config key's scale must be > 0, not {self.scale}")

    def in_file(self, value: Any) -> Any:
        """A field's value as the file writes it (in the file's unit)."""
        return value / self.scale if self.scale != 1.0 else value

    def in_field(self, value: Any) -> Any:
        """A value read from the file, in the field's unit."""
        return value * self.scale if self.scale != 1.0 else value


@dataclass(frozen=True, slots=True)
class NotAKey:
    """A field of a section that the file does not set, and why."""

    why: str


@dataclass(frozen=True, slots=True)
class Section:
    """A field of Config that is a section of the file ([name]), a settings dataclass; or, if its
    default is a dict keyed by an enum, one table per member ([name.member]), each an `each`."""

    doc: str
    each: str = ""


def _field(default: Any, factory: Any, spec: Key | NotAKey | Section) -> Any:
    if isinstance(default, (dict, list, set)):  # dataclasses refuse a mutable default: copy it per instance
        default, factory = MISSING, (lambda d=default: type(d)(d))
    return dataclasses.field(default=default, default_factory=factory, metadata={METADATA: spec})


def key(default: Any, doc: str, **more: Any) -> Any:
    """A key field with its default (a dict, list or set default is copied per instance) and
    documentation; `more`: the other attributes of Key."""
    return _field(default, MISSING, Key(doc, **more))


def not_a_key(why: str, default: Any = MISSING) -> Any:
    """A field that is no key of its section (set by the code, or from another key)."""
    return _field(default, MISSING, NotAKey(why))


def section(doc: str, factory: Callable[[], Any], each: str = "") -> Any:
    """A Config field holding a section, made by `factory`."""
    return _field(MISSING, factory, Section(doc, each))


def spec_of(f: Field) -> Key | NotAKey | Section | None:
    """What a field's metadata declares it to be (None: nothing, a mistake for a section's field)."""
    return f.metadata.get(METADATA)


def key_fields(cls: type) -> list[tuple[Field, Key]]:
    """A settings dataclass's key fields, in order, with their Key."""
    return [(f, s) for f in dataclasses.fields(cls) if isinstance(s := spec_of(f), Key)]


def section_fields(cls: type) -> list[tuple[Field, Section]]:
    """A dataclass's section fields, in order, with their Section."""
    return [(f, s) for f in dataclasses.fields(cls) if isinstance(s := spec_of(f), Section)]


def toml_name(f: Field) -> str:
    """A key field's name in the file."""
    spec = spec_of(f)
    return spec.toml if isinstance(spec, Key) and spec.toml else f.name


def entry_name(member: Any) -> str:
    """The key of one entry of an `entries` field: an enum member's value (or the key) in lower case."""
    return str(getattr(member, "value", member)).lower()
