"""Grasp version 1 beside version 2: ``python docs/findings/workspace_versions.py OLD.json NEW.json``.

Both files are ``tsigl workspace --json`` results of one skill (the shipped ones are in
reference-results/studies/workspace/). Prints a markdown table with one row per object: the median reach
per direction over its grasps (old → new), the smallest of those medians, the median joint margin at the
reset (fraction of the nearest limit's range) and the median tan θ_max.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _cell(v: float, unit: str) -> str:
    return f"{v:.3g}" if unit == "mm" else f"{v:.2f}"


def table(old: dict, new: dict) -> str:
    """The markdown table of the module docstring."""
    if old["unit"] != new["unit"] or old["directions"] != new["directions"]:
        raise ValueError("the two results measure different things (unit or directions differ)")
    u, dirs = new["unit"], new["directions"]
    head = ("| object | " + " | ".join(f"{d} ({u})" for d in dirs)
            + f" | smallest median ({u}) | joint margin at reset | tan θ_max |")
    lines = [head, "|---|" + "---|" * (len(dirs) + 3)]
    for obj in new["objects"]:
        if obj not in old["objects"]:
            continue
        o, n = old["objects"][obj], new["objects"][obj]
        cells = [f"{_cell(o['summary'][d]['median_reach'], u)} → {_cell(n['summary'][d]['median_reach'], u)}"
                 for d in dirs]
        small = [min(r["summary"][d]["median_reach"] for d in dirs) for r in (o, n)]
        marg = [r["grasp_summary"]["median_joint_margin"] for r in (o, n)]
        tans = [r["grasp_summary"]["median_tan_theta_max"] for r in (o, n)]
        tan = " → ".join("-" if t is None else f"{t:.2f}" for t in tans)
        lines.append(f"| {obj} | " + " | ".join(cells) + f" | {_cell(small[0], u)} → {_cell(small[1], u)} | "
                     f"{marg[0]:.3f} → {marg[1]:.3f} | {tan} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> None:
    if len(argv) != 2:
        raise SystemExit(__doc__.strip().splitlines()[0])
    old, new = (json.loads(Path(p).read_text()) for p in argv)
    print(table(old, new), end="")


if __name__ == "__main__":
    main(sys.argv[1:])
