"""The tables of an experiment's summary: number formatting, paper sources, budget notes and ``table.md``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tsigl.experiments import paper
from tsigl.experiments.plan import TrainJob


def _hms(s: float) -> str:
    """A duration for people: seconds below 90 s, minutes below 90 min, else hours."""
    s = max(0.0, float(s))
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def _fmt(x: Any, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return f"{x:.{nd}f}"


def _mean_std(xs: list[float], nd: int = 1) -> str:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return "—"
    if len(xs) == 1:
        return _fmt(float(xs[0]), nd)
    return f"{np.mean(xs):.{nd}f} ± {np.std(xs):.{nd}f}"


def _join_sources(*numbers: paper.PaperNumber | None) -> str:
    """The paper sources of ``numbers``, each part named once: the successes and drops of a method often
    come from the same section and figure ("§4.2.3 TSIGL bullet; Fig. 7(b)" and "…; Fig. 7(b) table")."""
    parts = [part.strip() for x in numbers if x for part in x.source.split(";")]
    return "; ".join(dict.fromkeys(p for p in parts if p)) or "—"


def _budget_notes(jobs: list[TrainJob], default_steps: dict[str, int]) -> list[str]:
    notes = []
    for task, budget in default_steps.items():
        tj = [j for j in jobs if j.task == task and not j.reused]
        if tj and (tj[0].steps < budget or tj[0].envs != 96):
            notes.append(f"Budget below the paper's on {task}: {tj[0].envs} envs x {tj[0].steps} steps/env "
                         f"(paper: 96 envs x ~{budget} steps); compare the numbers with that in mind.")
    return notes


def markdown_tables(summary: dict[str, Any]) -> str:
    """``table.md``: every table of ``summary`` (ours beside the paper's), its notes and the command."""
    lines = [f"# {summary['title']}", "", f"Paper: {summary['paper_figure']}. Command: `{summary['command']}`", ""]
    for t in summary["tables"]:
        lines += [f"## {t['title']}", "", "| " + " | ".join(t["columns"]) + " |",
                  "|" + "|".join("---" for _ in t["columns"]) + "|"]
        lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in t["rows"]]
        lines.append("")
        lines += [f"- {n}" for n in t.get("notes", [])]
        lines.append("")
    if summary.get("notes"):
        lines += [f"- {n}" for n in summary["notes"]] + [""]
    return "\n".join(lines)
