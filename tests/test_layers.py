"""The house's layers: what runs on the line never imports the simulator, the evaluation, the
dashboard's server or the command line; and no module grows past what a newcomer can read."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import parcelorient

PACKAGE = Path(parcelorient.__file__).parent
# the stages and wiring of a running line (the simulator's own source adapter is the one door to sim/)
RUNTIME = ["types.py", "camera.py", "placement.py", "iso780.py", "observe.py", "messages.py", "health.py",
           "pipeline.py", "config.py", "config_keys.py", "config_sections.py", "config_doc.py", "detect", "measure",
           "line", "sinks", "sources", "marks/__init__.py", "marks/reader.py"]
ABOVE = ("parcelorient.sim", "parcelorient.evaluate", "parcelorient.dashboard", "parcelorient.cli",
         "parcelorient.bench", "parcelorient.datasets", "parcelorient.train", "parcelorient.marks.data",
         "parcelorient.marks.train")
DOORS = {"sources/sim.py"}  # the simulated conveyor as a frame source
MAX_LINES = 400


def _modules(names: list[str]) -> list[Path]:
    out: list[Path] = []
    for name in names:
        path = PACKAGE / name
        out += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return out


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


@pytest.mark.parametrize("path", [p for p in _modules(RUNTIME) if str(p.relative_to(PACKAGE)) not in DOORS],
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_runtime_stages_import_nothing_above_them(path):
    upward = sorted(m for m in _imports(path) if m.startswith(ABOVE))
    assert not upward, f"{path.relative_to(PACKAGE)} imports {upward}"


def test_no_module_is_longer_than_a_newcomer_can_read():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"
