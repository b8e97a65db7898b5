"""The stress tables of the filter study, from the ``result.json`` files that ``benchmarks/stress_million.sh``
leaves (one folder per task, method and policy): ``python benchmarks/stress_table.py DIR [--out FILE]``.

Per task, one row per method and policy: env-steps, drops (per object where any), the per-goal success rate
and the drops by cause; then per method with more than one of the three generated policies the sum over them.
Every number is read from the files. A run of a method with the grasp screen set by hand (``--set
grasp_screen=true``, which only ``tsigl-safe`` sets itself) is its own row, "METHOD, screened grasps"; so is a
run with any other task setting (``SETS=k_max=8000``), "METHOD, k_max=8000". A trained run's policy
(``--policy sample:RUN`` or ``run:RUN``) is a policy row of its own, after the three above, named by the run's
folder, and left out of the sums.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path

POLICIES = ("random", "bang-bang", "kmax")
METHODS = ("tsigl-safe", "tsigl", "tsigl-friction", "soft1")
SCREENED = ", screened grasps"


def label(r: dict) -> str:
    """The row's method: its name, with its revision where that is not the first (``method_revision``), and
    marked where the grasp screen or another task setting was set by hand."""
    overrides = dict(r.get("task_overrides", {}))
    screened = SCREENED if overrides.pop("grasp_screen", False) else ""
    revision = f", revision {r['method_revision']}" if r.get("method_revision", 1) != 1 else ""
    return r["method"] + revision + screened + "".join(f", {k}={v:g}" if isinstance(v, float) else f", {k}={v}"
                                           for k, v in sorted(overrides.items()))


def _order(m: str) -> tuple[int, str]:
    """Rows by method as :data:`METHODS` lists them, each plain run before its variants."""
    base = m.split(",")[0]
    return (METHODS.index(base) if base in METHODS else len(METHODS), m)


def load(root: Path) -> dict[tuple[str, str, str], dict]:
    out = {}
    for f in sorted(root.glob("*/result.json")):
        r = json.loads(f.read_text())
        out[(r["task"], label(r), r["policy"])] = r
    if not out:
        raise SystemExit(f"no */result.json under {root}")
    return out


def _policy_order(p: str) -> tuple[int, str]:
    return (POLICIES.index(p) if p in POLICIES else len(POLICIES), p)


def _policy_shown(p: str) -> str:
    """A stress policy as a row names it: a trained run's by its folder ("sampled from `RUN`")."""
    kind, sep, path = p.partition(":")
    if not sep:
        return p
    return f"{'sampled from' if kind == 'sample' else 'deterministic'} `{Path(path).name}`"


def _causes(c: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items(), key=lambda kv: -kv[1])) or "–"


def _shown(m: str) -> str:
    name, sep, rest = m.partition(",")
    return f"`{name}`" + sep + rest


def ratios(results: dict[tuple[str, str, str], dict], task: str, policy: str = "kmax") -> str:
    """Per object, the per-goal success rate of ``policy`` through ``tsigl-safe`` over that through the paper's
    filter, on every grasp and (where it ran) on the screened grasps: the test that the filter holds the
    object without freezing the hand."""
    safe = next((r for (t, m, p), r in results.items()
                 if (t, p) == (task, policy) and re.fullmatch(r"tsigl-safe(, revision \d+)?", m)), None)
    paper = results.get((task, "tsigl", policy))
    if safe is None or paper is None:
        return ""
    screened = results.get((task, "tsigl" + SCREENED, policy))
    head = "| object | `tsigl-safe` | `tsigl` | ratio |" + (" `tsigl`, screened grasps | ratio |" if screened else "")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for o, v in safe["objects"].items():
        a, b = v["goal_success_rate"], paper["objects"][o]["goal_success_rate"]
        row = f"| {o} | {a:.3f} | {b:.3f} | {a / b:.3f} |"
        if screened:
            c = screened["objects"][o]["goal_success_rate"]
            row += f" {c:.3f} | {a / c:.3f} |"
        rows.append(row)
    return (f"\nPer-goal success rate of `{policy}`, per object, and `tsigl-safe`'s over the paper filter's:\n\n"
            + "\n".join(rows) + "\n")


def table(results: dict[tuple[str, str, str], dict], task: str) -> str:
    rows = ["| method | policy | envs × steps per object | env-steps | drops | drops per object | goal success | causes |",
            "|---|---|---|---|---|---|---|---|"]
    sums: dict[str, dict] = defaultdict(lambda: {"steps": 0, "drops": 0, "reached": 0, "ended": 0, "n": 0})
    for m in sorted({k[1] for k in results if k[0] == task}, key=_order):
        for p in sorted({k[2] for k in results if k[:2] == (task, m)}, key=_policy_order):
            r = results[(task, m, p)]
            t = r["total"]
            per = ", ".join(f"{o} {v['drops']}" for o, v in r["objects"].items() if v["drops"]) or "–"
            rows.append(f"| {_shown(m)} | {_policy_shown(p)} | {r['envs']} × {r['steps']} | {t['env_steps']:,} "
                        f"| **{t['drops']}** | {per} | "
                        f"{t['goal_success_rate']:.3f} | {_causes(t['drops_by_cause'])} |")
            if p not in POLICIES:  # a trained run's policy: one policy among many, not a probe of the space
                continue
            s = sums[m]
            s["steps"] += t["env_steps"]
            s["drops"] += t["drops"]
            s["reached"] += t["goals_reached"]
            s["ended"] += t["goals_ended"]
            s["n"] += 1
    for m, s in sums.items():
        if s["n"] == 1:  # the method's one row is its sum
            continue
        rows.append(f"| {_shown(m)} | all {s['n']} | | {s['steps']:,} | **{s['drops']}** | | "
                    f"{s['reached'] / max(s['ended'], 1):.3f} | |")
    return "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the markdown here instead of printing it")
    a = ap.parse_args()
    res = load(a.root)
    seeds = sorted({r["seed"] for r in res.values()})
    phys = next(iter(res.values()))["physics"]
    objects = sorted({o for r in res.values() for o in r["objects"]})
    which = "All eight objects" if len(objects) == 8 else "Objects " + ", ".join(objects)
    # a result written before stress recorded the grasp version is of version 1, the only one there was
    versions = sorted({r.get("grasp_version", 1) for r in res.values()})
    hands = sorted({r.get("hand", "shadow") for r in res.values()})
    # likewise a result without a task revision is of the first (TaskConfig.task_revision); named once it is not
    revisions = sorted({r.get("task_revision", 1) for r in res.values()})
    task_rev = f" (task revision {', '.join(map(str, revisions))})" if revisions != [1] else ""
    text = (f"{which}, grasp version {', '.join(map(str, versions))}{task_rev}, hand {', '.join(hands)}, seed "
            f"{', '.join(map(str, seeds))}, physics {phys['physics_dt'] * 1000:g} ms with noslip "
            f"{phys['noslip_iterations']}, randomization on; from `python benchmarks/stress_table.py {a.root}`.\n")
    for task in sorted({k[0] for k in res}):
        text += f"\n**{task}**\n\n" + table(res, task) + ratios(res, task)
    if a.out:
        a.out.write_text(text)
    else:
        print(text, end="")


if __name__ == "__main__":
    main()
