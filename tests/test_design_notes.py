"""Docstrings point at the per-stage design notes (`lift_nb/<stage>/design.md#section`); every pointer
must name a note that exists and, with a `#section`, a heading of that note."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "lift_nb"
STAGES = ("segment", "disparity", "fitting", "register", "refine", "method", "render", "synthetic")
# "lift_nb/x/design.md#a" or a bare "design.md#a" (the note of the file's own package)
POINTER = re.compile(r"((?:lift_nb/[a-z_]+/)?design\.md)(#[\w\-]+)?")


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(note: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", note.read_text(encoding="utf-8"), flags=re.S)  # not code-block comments
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+)$", text, re.M)}


def test_every_stage_has_a_design_note():
    missing = [s for s in STAGES if not (PACKAGE / s / "design.md").is_file()]
    assert not missing, f"no design.md in {missing}"


def test_design_note_pointers_resolve():
    notes = {p: _anchors(p) for p in PACKAGE.rglob("design.md")}
    bad = []
    for f in sorted(PACKAGE.rglob("*.py")) + sorted(notes):
        for m in POINTER.finditer(f.read_text(encoding="utf-8")):
            path, anchor = m.group(1), m.group(2)
            note = ROOT / path if path.startswith("lift_nb/") else f.parent / "design.md"
            if note not in notes:
                bad.append(f"{f.relative_to(ROOT)}: {m.group(0)} (no such note)")
            elif anchor and anchor[1:] not in notes[note]:
                bad.append(f"{f.relative_to(ROOT)}: {m.group(0)} (no such section)")
    assert not bad, "broken design-note pointers:\n" + "\n".join(bad)
