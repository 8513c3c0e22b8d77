"""The config's documentation, made from the section dataclasses' field metadata
(parcelorient.config_keys): the TOML file `parcelorient config` prints (config.DEFAULT_TOML) and
the Markdown reference docs/CONFIG.md.

    python -m parcelorient.config_doc docs/CONFIG.md    # what `make config-docs` runs
"""

from __future__ import annotations

import enum
import json
import sys
from pathlib import Path
from typing import Any

from parcelorient.config_keys import Key, entry_name, key_fields, section_fields, toml_name
from parcelorient.config_sections import Config

TOML_HEADER = "# parcelorient configuration. Every key is optional; these are the defaults."
COMMENT_COLUMN = 26  # where the printed TOML's comments start, unless the line is longer

MARKDOWN_NOTICE = ("<!-- Made by `make config-docs` from the config dataclasses' field metadata "
                   "(parcelorient.config_doc); edit those, not this file. -->")
MARKDOWN_INTRO = (
    "`parcelorient config > parcelorient.toml` writes a config file with every key below, its default and a "
    "comment; `parcelorient config --check FILE` checks one; `--config FILE` (run, bench, evaluate, calibrate) "
    "reads it, and command-line options override the file. Every key is optional; an unknown key or a bad value "
    "is refused with the key's name.")


def toml_literal(value: Any) -> str:
    """A default as TOML writes it: enums by their value, a path as a string, None as ""."""
    if isinstance(value, enum.Enum):
        return toml_literal(value.value)
    if value is None:
        return '""'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (str, Path)):
        return json.dumps(str(value), ensure_ascii=False)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    raise TypeError(f"no TOML literal for {value!r}")


def _tables(config: Config) -> list[tuple[str, list[tuple[str, Any]]]]:
    """(section doc, [(table name, defaults)]) per section: one table, or one per enum member."""
    out = []
    for f, spec in section_fields(Config):
        value = getattr(config, f.name)
        if isinstance(value, dict):
            out.append((spec.doc, [(f"{f.name}.{m.value}", t) for m, t in value.items()]))
        else:
            out.append((spec.doc, [(f.name, value)]))
    return out


def _keys(table: Any) -> list[tuple[str, Key, Any, bool]]:
    """(name in the file, Key, default in the file's unit, whether it is the first of its field) for
    each key of a section's table (an `entries` field has several)."""
    out = []
    for f, spec in key_fields(type(table)):
        value = getattr(table, f.name)
        if spec.entries:
            out += [(entry_name(m), spec, v, i == 0) for i, (m, v) in enumerate(value.items())]
        else:
            out.append((toml_name(f), spec, spec.in_file(value), True))
    return out


def _toml_line(text: str, doc: str) -> str:
    return f"{text:<{COMMENT_COLUMN - 2}}  # {doc}" if doc else text


def _toml_keys(table: Any, comments: bool) -> list[str]:
    """key = value lines, commented (an entries field's doc once, on its first entry) or not."""
    return [_toml_line(f"{name} = {toml_literal(value)}", spec.doc if comments and first else "")
            for name, spec, value, first in _keys(table)]


def config_toml() -> str:
    """Every key with its default and a comment, section by section, as `parcelorient config` prints it;
    a section of one table per camera has its comments on the first table only."""
    config = Config()
    lines = [TOML_HEADER, *_toml_keys(config, True)]
    for doc, tables in _tables(config):
        for i, (name, table) in enumerate(tables):
            lines += ["", _toml_line(f"[{name}]", doc if i == 0 else ""), *_toml_keys(table, i == 0)]
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """Text for a Markdown table cell: pipes escaped, and a `<` outside code spans (no HTML tag)."""
    parts = text.split("`")
    parts[::2] = [p.replace("<", "&lt;") for p in parts[::2]]
    return "`".join(parts).replace("|", "\\|")


def _markdown_table(tables: list[tuple[str, Any]]) -> list[str]:
    """key | default | meaning for a section; a default that differs between its tables is given per table."""
    rows = ["| key | default | meaning |", "|---|---|---|"]
    columns = [_keys(table) for _, table in tables]
    labels = [name.rsplit(".", 1)[-1] for name, _ in tables]
    for i, (name, spec, value, _) in enumerate(columns[0]):
        values = [column[i][2] for column in columns]
        if all(v == value for v in values):
            default = f"`{toml_literal(value)}`"
        else:
            default = ", ".join(f"{label} `{toml_literal(v)}`" for label, v in zip(labels, values, strict=True))
        meaning = spec.doc + (f"; {spec.details}" if spec.details else "")
        rows.append(f"| `{name}` | {_cell(default)} | {_cell(meaning)} |")
    return rows


def config_markdown() -> str:
    """docs/CONFIG.md: how to write and check a config file, then a table per section."""
    config = Config()
    lines = ["# Configuration", "", MARKDOWN_NOTICE, "", MARKDOWN_INTRO, "", "## Top-level keys", "",
             *_markdown_table([("", config)])]
    for doc, tables in _tables(config):
        heading = " and ".join(f"`[{name}]`" for name, _ in tables)
        lines += ["", f"## {heading}", "", _cell(doc[:1].upper() + doc[1:]) + ".", "", *_markdown_table(tables)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write docs/CONFIG.md's text to the file named, or to stdout."""
    args = sys.argv[1:] if argv is None else argv
    text = config_markdown()
    if args:
        Path(args[0]).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
