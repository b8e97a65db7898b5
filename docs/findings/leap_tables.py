"""The LEAP hand's fixed-gain and trained per-goal rates as a table: ``python docs/findings/leap_tables.py``.

Reads the evaluations shipped in ``reference-results/leap/eval/`` (made by ``tsigl eval --hand leap --task
skill2-reposition --method tsigl-safe --policy ftodg --ftodg-action A --objects train --envs 16 --max-steps
400 --json`` for A = 0 and 1, ``tsigl eval --run reference-results/leap/train-s0`` with the same envs and
steps, and ``tsigl goals --hand leap --task skill2-reposition --json``) and writes
``reference-results/leap/fixed-gains.md``, which ``docs/findings/leap-hand.md`` includes.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EVAL = ROOT / "reference-results" / "leap" / "eval"
ROWS = (("ftodg-0.json", "fixed mid gains (FTODG, action 0)"), ("ftodg-1.json", "fixed K_max (action 1)"),
        ("trained.json", "trained, reference-results/leap/train-s0"))


def table() -> str:
    evals = {name: json.loads((EVAL / name).read_text()) for name, _ in ROWS}
    objects = list(evals[ROWS[0][0]]["objects"])
    lines = ["| policy | " + " | ".join(objects) + " | mean | drops |", "|---|" + "---|" * (len(objects) + 2)]
    for name, label in ROWS:
        res = evals[name]["objects"]
        rates = [res[o]["goal_success_rate"] for o in objects]
        drops = sum(res[o]["drops"] for o in objects)
        cells = " | ".join(f"{r:.3f}" for r in rates)
        lines.append(f"| {label} | {cells} | {sum(rates) / len(rates):.3f} | {drops} |")
    goals = json.loads((EVAL / "goals.json").read_text())
    lines += ["", f"Per-goal rates on the training objects (16 envs × 400 control steps each). The goals "
              f"(`tsigl goals --hand leap`): median step {goals['median_step'] * 1e3:.1f} mm against δ = "
              f"{goals['delta'] * 1e3:.1f} mm ({goals['median_step'] / goals['delta']:.1f} δ), "
              f"{goals['inside_delta_at_draw']:.0%} of them within δ when drawn."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    out = ROOT / "reference-results" / "leap" / "fixed-gains.md"
    out.write_text(table())
    print(out.read_text(), end="")
