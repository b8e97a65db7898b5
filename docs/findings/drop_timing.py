"""When a stress run's drops come, against its goal steps: the figures quoted in safe-filter.md.

    python docs/findings/drop_timing.py STRESS_DIR [--write]

STRESS_DIR is a `tsigl stress --out` folder. Its ``drops_OBJECT.jsonl`` files (one record per drop, written by
the drop forensics) are large and not shipped; ``--write`` keeps the fields this script reads in
``STRESS_DIR/drop-timing.json``, which it reads instead where the drop files are gone. It prints how many
drops came within 4 control steps of a goal switch, the goal step before each drop against the task's
distribution of consecutive goals (``tsigl goals``), the primary causes and the motors that saturated.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

FIELDS = ("object", "env", "steps_since_goal", "goal_jump_mm", "saturated_joint")
SOON = 4  # control steps (0.2 s) after a goal switch


def load(folder: Path) -> tuple[dict, list[dict]]:
    """The run's ``result.json`` and the fields of its drops that this page reads."""
    if not (folder / "result.json").is_file():
        raise FileNotFoundError(f"{folder} is not a finished `tsigl stress --out` folder (no result.json)")
    res = json.loads((folder / "result.json").read_text())
    files = sorted(folder.glob("drops_*.jsonl"))
    if files:
        drops = []
        for f in files:
            for line in f.read_text().splitlines():
                d = json.loads(line)
                drops.append({**{k: d.get(k) for k in FIELDS}, "primary": (d.get("classification") or {}).get("primary")})
        return res, drops
    kept = folder / "drop-timing.json"
    if not kept.is_file():
        raise FileNotFoundError(f"{folder} holds neither drops_*.jsonl nor drop-timing.json")
    return res, json.loads(kept.read_text())["drops"]


def summary(res: dict, drops: list[dict]) -> dict:
    """The figures: drops within SOON control steps of a goal, the goal steps before drops against the task's
    consecutive-goal distances, the primary causes and the saturated joints."""
    from tsigl.tasks.config import TaskConfig
    from tsigl.tasks.goal_stats import goal_statistics
    from tsigl.tasks.registry import task_config

    if res.get("total", {}).get("drops") != len(drops):
        raise ValueError(f"the run counts {res.get('total', {}).get('drops')} drops, its drop records {len(drops)}")
    jumps = [d["goal_jump_mm"] for d in drops if d["goal_jump_mm"] is not None]
    if "task_config" in res:
        cfg = TaskConfig.from_dict(res["task_config"])
    else:  # a run from before stress results recorded their task: its task, method, version and overrides
        cfg = task_config(res["task"], method=res["method"], grasp_version=res.get("grasp_version", 1),
                          **res.get("task_overrides", {}))
    task = goal_statistics(cfg, draws=20000, seed=0)
    return {
        "drops": len(drops),
        f"within_{SOON}_steps_of_a_goal": sum(1 for d in drops if (d["steps_since_goal"] or 99) <= SOON),
        "steps_since_goal": dict(sorted(Counter(d["steps_since_goal"] for d in drops).items(), key=lambda kv: kv[0] or 0)),
        "goal_jump_mm_quartiles": [round(float(q), 1) for q in np.quantile(jumps, (0.25, 0.5, 0.75))] if jumps else None,
        "task_step_quartiles_mm": [round(1000 * q, 1) for q in task["step_quartiles"]],
        "primary": dict(Counter(d["primary"] for d in drops).most_common()),
        "saturated_joints": dict(Counter(j for d in drops for j in (d["saturated_joint"] or {}).values()).most_common()),
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    p.add_argument("--write", action="store_true", help="keep the drops' fields in FOLDER/drop-timing.json")
    a = p.parse_args(argv)
    try:
        res, drops = load(a.folder)
        out = summary(res, drops)
    except (FileNotFoundError, ValueError) as e:
        sys.exit(f"error: {e}")
    if a.write:
        (a.folder / "drop-timing.json").write_text(json.dumps({"fields": [*FIELDS, "primary"], "drops": drops}) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
