"""The claims table: one row per claim (:class:`ClaimRow`), and its markdown, written between markers.

:mod:`tsigl.experiments.claims` computes the rows from a results folder; this module only records and prints
them, so a table can be rendered or rewritten in a file (``tsigl claims --write``) without the results.
Only the standard library is imported.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

Verdict = bool | str  # True, False, "partial" or "missing"


@dataclass(frozen=True)
class ClaimRow:
    """One claim and our verdict on it."""

    key: str
    claim: str
    by: str  #: "paper" or "ours"
    figure: str  #: where the paper shows it ("—" for ours)
    paper: str  #: the paper's figure, in its wording
    ours: str  #: ours, computed from the results folder
    reproduced: Verdict
    rule: str  #: how ``reproduced`` is decided
    commands: tuple[str, ...] = ()  #: the commands that made the files used (or would make missing ones)
    sources: tuple[str, ...] = ()  #: the files read, relative to the results folder
    task: str = ""  #: the grasp versions of the tasks its sources ran ("grasps v1"; provenance.grasp_versions)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["commands"], d["sources"] = list(self.commands), list(self.sources)
        return d


# ---- output ---------------------------------------------------------------------------------------
def verdict_text(v: Verdict) -> str:
    return {True: "yes", False: "no"}.get(v, v) if isinstance(v, bool) else str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


#: table styles: the columns each has (``summary`` for the README, ``commands`` for docs/results/claims.md)
STYLES: dict[str, tuple[str, ...]] = {
    "summary": ("claim", "paper's figure", "reproduced"),
    "full": ("claim", "paper's figure", "paper", "ours", "reproduced", "task"),
    "commands": ("claim", "paper's figure", "paper", "ours", "reproduced", "task", "made by"),
}


def render_markdown(rows: list[ClaimRow], style: str = "full") -> str:
    """The claims as a markdown table, with the columns of ``style`` (see :data:`STYLES`)."""
    if style not in STYLES:
        raise ValueError(f"unknown table style {style!r}; choose from {', '.join(STYLES)}")
    head = STYLES[style]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for x in rows:
        cell = {"claim": x.claim + (" (ours)" if x.by == "ours" else ""), "paper's figure": x.figure,
                "paper": x.paper, "ours": x.ours, "reproduced": f"**{verdict_text(x.reproduced)}**",
                "made by": "<br>".join(f"`{c}`" for c in x.commands), "task": x.task}
        lines.append("| " + " | ".join(_cell(cell[c]) for c in head) + " |")
    return "\n".join(lines) + "\n"


def marked_block(text: str, name: str = "claims") -> str | None:
    """The text between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` (stripped), or None."""
    m = re.search(rf"<!-- {name}:begin -->\n(.*?)<!-- {name}:end -->", text, re.S)
    return None if m is None else m.group(1).strip() + "\n"


def replace_block(text: str, block: str, name: str = "claims") -> str:
    """``text`` with its marked block replaced by ``block``; ValueError if the markers are missing."""
    if marked_block(text, name) is None:
        raise ValueError(f"no <!-- {name}:begin --> ... <!-- {name}:end --> markers")
    return re.sub(rf"(<!-- {name}:begin -->\n).*?(<!-- {name}:end -->)", lambda m: m.group(1) + block + m.group(2),
                  text, flags=re.S)


#: marker name -> the style of the table between its markers
MARKERS: dict[str, str] = {"claims-summary": "summary", "claims": "full", "claims-commands": "commands"}


def write_tables(path: str | Path, rows: list[ClaimRow]) -> list[str]:
    """Rewrite every marked claims table in the file ``path`` (``<!-- NAME:begin -->`` ... ``<!-- NAME:end -->``
    for each NAME of :data:`MARKERS`); returns the marker names found, ValueError if none."""
    path = Path(path)
    text = path.read_text()
    found = [name for name in MARKERS if marked_block(text, name) is not None]
    if not found:
        raise ValueError(f"{path}: no claims table markers (<!-- NAME:begin --> with NAME one of {', '.join(MARKERS)})")
    for name in found:
        text = replace_block(text, render_markdown(rows, MARKERS[name]), name)
    path.write_text(text)
    return found


__all__ = ["MARKERS", "STYLES", "ClaimRow", "Verdict", "marked_block", "render_markdown", "replace_block",
           "verdict_text", "write_tables"]
