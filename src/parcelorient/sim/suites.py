"""The built-in scenario suites: folders of scenarios, each varying one parameter of its base.

lab       thesis Table 6.2 (colour, distance, light, noise, parcel count, size)
field     thesis Table 6.3 (orientation, size, spacing, speed)
tracking  parcels close together at 2 and 2.5 m/s, 1 to 10 in view, attached
realistic real cartons under a real depth camera: rounded edges, 0-5 mm gaps, tilted and bulging
          tops, cables, RealSense-like depth errors, exposure drift, rolling shutter (issue 15)
marks     real printed marks on realistic cartons: inks, contrast, sizes, panels, wear, covers,
          arrow-like graphics that are no mark, a fast dim belt (issue 16)
thesis    lab and field; all: lab, field and tracking (the suites figures have been compared on
          since before `realistic`, which is judged on its own)
"""

from __future__ import annotations

import enum
from pathlib import Path

from parcelorient.sim.scenario import BUILTIN_DIR, Scenario, load_scenario


class Suite(enum.Enum):
    LAB = "lab"
    FIELD = "field"
    TRACKING = "tracking"
    REALISTIC = "realistic"
    MARKS = "marks"
    THESIS = "thesis"
    ALL = "all"


FOLDERS: dict[Suite, tuple[str, ...]] = {
    Suite.LAB: ("lab",), Suite.FIELD: ("field",), Suite.TRACKING: ("tracking",),
    Suite.REALISTIC: ("realistic",), Suite.MARKS: ("marks",),
    Suite.THESIS: ("lab", "field"), Suite.ALL: ("lab", "field", "tracking"),
}


def suite_scenarios(suite: Suite) -> list[Path]:
    """The scenario files of a suite, without the base they vary."""
    return [p for folder in FOLDERS[suite] for p in sorted((BUILTIN_DIR / folder).glob("*.toml")) if p.stem != "base"]


def load(path: str | Path, seed: int | None = None) -> Scenario:
    """A scenario file or built-in name, its seed replaced where one is given."""
    s = load_scenario(path)
    return s if seed is None else s.with_seed(seed)
