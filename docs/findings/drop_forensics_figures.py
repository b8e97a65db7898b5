"""Tables and figures of docs/findings/drop-forensics.md from `tsigl stress --out` folders.

    python docs/findings/drop_forensics_figures.py STRESS_ROOT

STRESS_ROOT holds one folder per run, named METHOD_TASK_POLICY (as the commands in drop-forensics.md
write them). Prints the markdown tables and the statistics quoted in the text, and writes
drop-forensics-timeline.png and drop-forensics-goal-step.png next to this file.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tsigl.experiments.forensics import CAUSES  # noqa: E402

HERE = Path(__file__).parent
FIGURE_COMMAND = "python docs/findings/drop_forensics_figures.py /tmp/stress"


def load(root: Path, name: str):
    d = root / name
    res = json.loads((d / "result.json").read_text())
    drops = []
    for obj in res["objects"]:
        f = d / f"drops_{obj}.jsonl"
        drops += [json.loads(line) for line in f.read_text().splitlines()] if f.exists() else []
    return res, drops


def causes_table(res) -> str:
    rows = ["| object | env-steps | drops | goal success | primary causes | all flags | steps after goal |",
            "|---|---|---|---|---|---|---|"]
    for obj, v in list(res["objects"].items()) + [("**total**", res["total"])]:
        prim = ", ".join(f"{k} {n}" for k, n in v.get("drops_by_cause", {}).items()) or "–"
        flags = ", ".join(f"{k} {n}" for k, n in v.get("drops_with_flag", {}).items()) or "–"
        sg = ", ".join(f"{k}: {n}" for k, n in v.get("steps_since_goal", {}).items()) or "–"
        rate = v["goal_success_rate"]
        rows.append(f"| {obj} | {v['env_steps']} | {v['drops']} | {rate:.3f} | {prim} | {flags} | {sg} |"
                    if rate is not None else f"| {obj} | {v['env_steps']} | {v['drops']} | – | {prim} | {flags} | {sg} |")
    return "\n".join(rows)


def goal_step_index(ev) -> int | None:
    """Physics step of the window at which the last new goal took effect (None if none in the window)."""
    ga = ev["goal_age"]
    ks = [k for k in range(1, len(ga)) if ga[k] == 1]
    return ks[-1] * ev["substeps"] if ks else None


def stats(drops) -> dict:
    out: Counter = Counter()
    lag_ms, pre_n, pre_ratio, pre_cmd, post_cmd, angle, spike, model_err = [], [], [], [], [], [], [], []
    for ev in drops:
        out["drops"] += 1
        out["replayed"] += bool(ev["reproduces_drop"])
        c = ev["classification"]
        lost = c["contact_lost"]
        g = goal_step_index(ev)
        spike.append(max(ev["max_normal"]))
        if lost is None:
            continue
        if g is not None and lost["step"] >= g:
            lag_ms.append((lost["step"] - g) * ev["dt"] * 1000)
            n = np.asarray(ev["normal"])
            r = np.asarray(ev["ratio"])
            cr = np.asarray(ev["cmd_ratio"])
            if g >= ev["substeps"]:  # the steady grasp: the control step before the goal step
                sl = slice(g - ev["substeps"], g)
                pre_n += n[sl].mean(0).tolist()
                pre_ratio.append(r[sl].max())
                pre_cmd.append(cr[sl][n[sl] > 0.05].max() if (n[sl] > 0.05).any() else np.nan)
                angle += np.asarray(ev["normal_angle"])[sl][n[sl] > 0.05].tolist()
                cn = np.asarray(ev["cmd_normal"])[sl]
                model_err += (cn - n[sl])[n[sl] > 0.05].tolist()
            post = cr[g:g + 3][n[g:g + 3] > 0.05]
            post_cmd.append(post.max() if post.size else np.nan)
    return {"counts": dict(out), "lag_ms": np.array(lag_ms), "pre_normal": np.array(pre_n),
            "pre_ratio": np.array(pre_ratio), "pre_cmd": np.array(pre_cmd), "post_cmd": np.array(post_cmd),
            "angle": np.array(angle), "spike": np.array(spike), "model_err": np.array(model_err)}


def timeline(ev, path: Path, title: str) -> None:
    T = len(ev["normal"])
    t = (np.arange(T) - T) * ev["dt"] * 1000
    g = goal_step_index(ev)
    fig, ax = plt.subplots(3, 2, figsize=(8.4, 5.6), sharex="col", gridspec_kw={"width_ratios": [2, 1]})
    series = [("normal", "real normal force, N", None), ("ratio", "real |f_t| / (μ f_n)", 1.0),
              ("cmd_ratio", "commanded |F_t| / (μ F_n)\nabout the real normal", 1.0)]
    for row, (key, label, ref) in enumerate(series):
        y = np.minimum(np.asarray(ev[key], float), 10)
        for col in (0, 1):
            a = ax[row, col]
            for f, name in enumerate(ev["fingers"]):
                a.plot(t, y[:, f], label=name, marker="." if col else None, ms=3)
            if ref is not None:
                a.axhline(ref, color="k", lw=0.6, ls=":")
            if g is not None:
                a.axvline(t[g], color="r", lw=0.8, ls="--")
            if key == "cmd_ratio":
                a.set_yscale("log")
        ax[row, 0].set_ylabel(label)
    if g is not None:
        ax[0, 1].set_xlim(t[g] - 6, t[g] + 14)
    ax[0, 0].legend(loc="upper left", fontsize=8)
    ax[0, 0].set_title(title, fontsize=9)
    ax[0, 1].set_title("zoom: 20 ms about the goal step", fontsize=9)
    ax[2, 0].set_xlabel("ms before the drop is detected (red: the new goal takes effect)")
    ax[2, 1].set_xlabel("ms (one dot per 2 ms physics step)")
    fig.text(0.01, 0.005, f"made by: {FIGURE_COMMAND}", fontsize=6, color="0.4")
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _label(name: str) -> str:
    method, task, policy = name.split("_")
    return f"{method}, {task.split('-')[0]}, {policy}"


def goal_step_figure(groups: dict[str, dict], cf: dict[str, dict], path: Path) -> None:
    fig, ax = plt.subplots(1, 3, figsize=(10.5, 3.4), gridspec_kw={"width_ratios": [1, 1, 0.9]})
    bins = np.arange(0, 62, 2)
    for name, s in groups.items():
        if s["lag_ms"].size:
            ax[0].hist(s["lag_ms"], bins=bins, histtype="step", lw=1.5, label=f"{_label(name)} ({s['lag_ms'].size})")
        n = min(len(s["pre_cmd"]), len(s["post_cmd"]))
        ok = np.isfinite(s["pre_cmd"][:n]) & np.isfinite(s["post_cmd"][:n])
        if ok.any():
            ax[1].scatter(s["pre_cmd"][:n][ok], np.minimum(s["post_cmd"][:n][ok], 50), s=12, label=_label(name))
    ax[0].set_xlabel("first contact lost, ms after the new goal")
    ax[0].set_ylabel("drops")
    ax[0].legend(fontsize=7)
    ax[1].set_yscale("log")
    ax[1].axhline(1, color="k", lw=0.6, ls=":")
    ax[1].axvline(1, color="k", lw=0.6, ls=":")
    ax[1].set_xlabel("commanded cone ratio,\ncontrol step before the goal step")
    ax[1].set_ylabel("same, first 3 physics steps after it")
    ax[1].legend(fontsize=7)
    names = list(cf)
    width = 0.8 / max(len(names), 1)
    for k, name in enumerate(names):
        c = cf[name]
        variants = [v for v in c if v != "drops"]
        ax[2].bar(np.arange(len(variants)) + k * width, [c[v] for v in variants], width,
                  label=f"{_label(name)} ({c['drops']} drops)")
        ax[2].set_xticks(np.arange(len(variants)) + width * (len(names) - 1) / 2,
                         [v.replace("goal_", "").replace("_", " ") for v in variants], fontsize=7, rotation=20)
    ax[2].set_ylabel("drops again, rerun from the goal step")
    ax[2].legend(fontsize=7)
    fig.text(0.01, 0.005, f"made by: {FIGURE_COMMAND}", fontsize=6, color="0.4")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def counterfactuals(root: Path) -> dict[str, dict]:
    """Per run of ROOT/cf and ROOT made with ``stress --counterfactual``: the counterfactual counts summed over
    its objects."""
    out: dict[str, dict] = {}
    for d in sorted(root.glob("cf/*/result.json")) + sorted(root.glob("*/result.json")):
        res = json.loads(d.read_text())
        if not res.get("counterfactual"):
            continue
        tot: Counter = Counter()
        for v in res["objects"].values():
            tot.update(v.get("counterfactual", {}))
        out[d.parent.name] = dict(tot)
        print(f"\ncounterfactual {d.parent.name}: " + ", ".join(f"{k} {v}" for k, v in tot.items()))
        for obj, v in res["objects"].items():
            print(f"  {obj}: drops {v['drops']}, {v.get('counterfactual')}")
    return out


def main(root: str) -> None:
    root = Path(root)
    runs = sorted(p.name for p in root.iterdir() if (p / "result.json").exists() and p.name != "cf")
    groups, all_drops = {}, {}
    for name in runs:
        res, drops = load(root, name)
        all_drops[name] = drops
        print(f"\n### {name}\n")
        print(causes_table(res))
        s = stats(drops)
        groups[name] = s
        c = s["counts"]
        if c.get("drops"):
            lag = s["lag_ms"]
            print(f"\nreplays reproducing the drop: {c.get('replayed', 0)}/{c['drops']}; contact lost after a goal "
                  f"step in the window: {lag.size}; lag ms median {np.median(lag) if lag.size else float('nan'):.0f}, "
                  f"<= 10 ms: {(lag <= 10).sum()}; max contact force in the window median "
                  f"{np.median(s['spike']):.1f} N, max {s['spike'].max():.1f} N, > 50 N: {(s['spike'] > 50).sum()}")
            if s["pre_normal"].size:
                print(f"steady step before the goal: finger normal {np.percentile(s['pre_normal'], 5):.1f}-"
                      f"{np.percentile(s['pre_normal'], 95):.1f} N (5-95 %), largest real cone ratio per drop median "
                      f"{np.median(s['pre_ratio']):.2f}, commanded cone ratio median {np.nanmedian(s['pre_cmd']):.2f}"
                      f" -> after {np.nanmedian(s['post_cmd']):.2f}; angle real normal vs tip-to-VF median "
                      f"{np.median(s['angle']):.0f} deg (5-95 %: {np.percentile(s['angle'], 5):.0f}-"
                      f"{np.percentile(s['angle'], 95):.0f}); commanded minus real normal force median "
                      f"{np.median(s['model_err']):.1f} N (5-95 %: {np.percentile(s['model_err'], 5):.1f} to "
                      f"{np.percentile(s['model_err'], 95):.1f})")
    assert all(c in CAUSES for g in all_drops.values() for ev in g for c in ev["classification"]["flags"])
    # the timeline: the tsigl skill-2 K_max mustard-bottle drop with the median goal-step lag
    key = "tsigl_skill2-reposition_kmax"
    if key in all_drops:
        cands = [ev for ev in all_drops[key] if ev["object"] == "mustard_bottle" and goal_step_index(ev) is not None]
        if cands:
            ev = cands[len(cands) // 2]
            timeline(ev, HERE / "drop-forensics-timeline.png",
                     f"tsigl, skill 2, K_max, mustard bottle, env {ev['env']} (seed 7): "
                     f"goal step {ev['goal_jump_mm']:.1f} mm, μ = {ev['friction']:.2f}")
    sel = {k: v for k, v in groups.items() if k.startswith("tsigl_")}
    goal_step_figure(sel, counterfactuals(root), HERE / "drop-forensics-goal-step.png")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/stress")
