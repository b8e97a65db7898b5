"""Time estimates of a plan: the wall time of what is left, with the source of every speed, as printed first.

Speeds come from :data:`SPEED_TABLE`, env-steps/s we measured on this 2-core machine (see its docstring),
unless the run itself, or else other seeds of its method in the same folder, already logged a speed (then
their median is used), or ``calibrate=True`` asks for a short timed training run per task first. Each
estimate says its source.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from tsigl.tasks.methods import METHOD_RECORDS
from tsigl import jsonio
from tsigl.experiments import paper
from tsigl.experiments.catalog import Log, _task_overrides
from tsigl.experiments.kinds.deploy import _eval_cached
from tsigl.experiments.kinds.grasp import _grasp_cached
from tsigl.experiments.kinds.step import _step_cached
from tsigl.experiments.plan import Plan, TrainJob, _existing_iterations, _measured_speed, _run_seeds
from tsigl.experiments.tables import _hms

SPEED_TABLE: dict[str, dict[str, float]] = {
    "skill2-reposition": {"train": 265.0, "eval": 307.0},
    "skill3-reorient": {"train": 261.0, "eval": 291.0},
    "skill3-reorient-easy": {"train": 261.0, "eval": 291.0},
}
"""Env-steps/s of TSIGL measured on this 2-core machine with ``train(task, 'tsigl', envs=96, steps=48)``,
default PPO, third iteration, while other jobs kept the load average at 2-3: "train" = collection +
update, "eval" = collection only. skill3-reorient-easy differs from skill3-reorient in δ and T only, so it
takes the skill 3 figures. At a load average of 5 the same runs measured 85-95 env-steps/s (about 3x
slower): the estimate prints the current load, and ``--calibrate`` measures the speed now instead."""

METHOD_SPEED_FACTOR: dict[str, float] = {n: m.speed_factor for n, m in METHOD_RECORDS.items() if m.speed_factor != 1.0}
"""Speed of a method relative to TSIGL on the same task (its record's ``speed_factor``, where the measurements
behind each are named)."""

#: Skill 1 cost: wall seconds per simulated second of the 6-direction batch (cuboid, 19.2 s simulated
#: in 18.7 s at the default config; 5.4 s in 5.2 s at ramp_rate 10 / ramp_max 12), measured here.
GRASP_WALL_PER_SIM_S = 0.98


def _sibling_speed(job: TrainJob) -> tuple[float, list[str]] | None:
    """Median env-steps/s logged by the other runs of ``job``'s task and method at its envs in the same
    folder (earlier seeds, finished or not), and their names; None if there are none. They ran on this
    machine at this experiment's settings, which predicts a new seed better than any fixed table."""
    found: dict[str, float] = {}
    for seed in _run_seeds(job.dir.parent, job.method):
        d = job.dir.parent / f"{job.method}-s{seed}"
        if d == job.dir:
            continue
        try:
            c = json.loads((d / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if (c.get("task"), c.get("method"), c.get("envs")) != (job.task, job.method, job.envs):
            continue
        try:
            sps = _measured_speed(d)
        except ValueError:  # its last line is being written by a training beside this call
            continue
        if sps is not None:
            found[d.name] = sps
    return (float(statistics.median(found.values())), list(found)) if found else None


def calibrate(p: Plan, log: Log = print) -> dict[str, float]:
    """Env-steps/s per task from a 2-iteration training run at the plan's envs (the 2nd iteration's speed)."""
    from tsigl.rl.train import train

    speeds = {}
    for task in sorted({j.task for j in p.runs if not j.reused}):
        job = next(j for j in p.runs if j.task == task)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.time()
            train(task, "tsigl", envs=job.envs, steps=2 * job.ppo.num_steps_per_env, seed=0, out=tmp,
                  ppo=job.ppo, progress=False, **_task_overrides(p.config))
            rows = jsonio.read_jsonl(Path(tmp) / "metrics.jsonl", missing_ok=True)
        speeds[task] = float(rows[-1]["steps_per_s"])
        log(f"calibration: {task} {speeds[task]:.0f} env-steps/s at {job.envs} envs ({time.time() - t0:.0f} s)")
    return speeds


def measured_layout(p: Plan, log: Log = print) -> dict[str, int] | None:
    """How to share this machine's cores among the plan's runs, from :func:`tsigl.bench.train.layouts` timed
    now on its first training task to run: the ``runs`` side by side and ``threads`` each that train fastest
    in all. None when the plan trains nothing."""
    from tsigl.bench.train import layouts

    todo = [j for j in p.runs if not j.reused]
    if not todo:
        return None
    lay = layouts(todo[0].task, envs=todo[0].envs, iterations=2)
    log("layouts: " + ", ".join(f"{r['runs']} run(s) x {r['threads']} thread(s) {r['env_steps_per_s']:.0f} env-steps/s"
                                for r in lay["layouts"])
        + f"; best: {lay['best']['runs']} side by side, {lay['best']['threads']} thread(s) each")
    return dict(lay["best"])


def _lanes_wall(seconds: list[float], lanes: int) -> float:
    """Wall time of jobs of ``seconds`` each, ``lanes`` at a time, started in order as lanes free up."""
    ends = [0.0] * max(1, lanes)
    for s in seconds:
        ends[ends.index(min(ends))] += s
    return max(ends)


def estimate(p: Plan, calibrated: dict[str, float] | None = None) -> dict[str, Any]:
    """Expected wall-clock seconds of what is left to do in ``p``, with the source of every speed."""
    cfg = p.config
    out: dict[str, Any] = {"train_s": 0.0, "eval_s": 0.0, "grasp_s": 0.0, "sources": {}, "runs_left": 0}
    run_s: list[float] = []
    if p.objects:
        from tsigl.experiments.grasp_test import GraspTestConfig

        g = cfg.grasp or GraspTestConfig()
        sim_s = 2 * g.settle + (g.ramp_max_n - g.ramp_start_n) / g.ramp_rate + g.pulse_end + g.return_after
        cached = sum(_grasp_cached(p, o, g) for o in p.objects)
        out["grasp_s"] = (len(p.objects) - cached) * sim_s * GRASP_WALL_PER_SIM_S
        out["sources"]["grasp"] = (f"{GRASP_WALL_PER_SIM_S} wall s per simulated s, measured on the cuboid (upper "
                                   f"bound: the ramp stops early once every direction slipped)")
    for job in p.runs:
        if job.reused:
            continue
        left = job.iterations - min(_existing_iterations(job.dir), job.iterations)
        if left == 0:
            continue
        out["runs_left"] += 1
        f = METHOD_SPEED_FACTOR.get(job.method, 1.0)
        by = f" x {f} for {job.method}" if f != 1 else ""
        sps, src = _measured_speed(job.dir), "median of this run's logged iterations"
        sib = _sibling_speed(job) if sps is None else None
        if sib is not None:
            sps, src = sib[0], f"median logged by {', '.join(sib[1])} in this folder"
        if sps is None and calibrated and job.task in calibrated:
            sps, src = calibrated[job.task] * f, f"TSIGL calibration just now{by}"
        if sps is None:
            sps = SPEED_TABLE.get(job.task, SPEED_TABLE["skill2-reposition"])["train"] * f
            src = f"SPEED_TABLE, measured here at load 2-3{by}"
        run_s.append(left * job.ppo.num_steps_per_env * job.envs / sps)
        out["sources"][job.key] = f"{sps:.0f} env-steps/s ({src})"
    # side by side, each run at the speed above (measured alone, runs beside each other go somewhat slower)
    out["train_s"] = _lanes_wall(run_s, cfg.parallel or 1)
    from tsigl.tasks.registry import task_config

    envs = cfg.eval_envs or cfg.envs
    for ev in p.evals:
        if _eval_cached(ev, cfg):
            continue
        tc = task_config(ev.task)
        if ev.is_search:  # a best-fixed level: its own size, on the training objects
            cap, n_obj, n_env = cfg.search_max_steps, len(ev.objects), cfg.search_envs
        else:
            cap = cfg.eval_max_steps or tc.goal_steps * tc.goals.max_successes + 10
            n_obj, n_env = len(paper.DEPLOY_OBJECTS), envs
        rate = SPEED_TABLE[ev.task]["eval"]
        if calibrated and ev.task in calibrated:  # collection runs faster than training by the table's ratio
            rate = calibrated[ev.task] * rate / SPEED_TABLE[ev.task]["train"]
        out["eval_s"] += n_obj * n_env * cap / rate
        out["sources"]["evaluation"] = ("SPEED_TABLE collection speed; upper bound: every object runs until its "
                                        "slowest env resets (at most 50 goals x T)")
    for st in p.steps:
        if not _step_cached(st, cfg):
            out["eval_s"] += cfg.step_envs * cfg.step_time / 0.05 / SPEED_TABLE["skill3-reorient"]["eval"] + 5
    out["total_s"] = out["train_s"] + out["eval_s"] + out["grasp_s"]
    return out


def describe(p: Plan, est: dict[str, Any]) -> str:
    """The plan and its expected wall time, as printed before an experiment starts."""
    cfg = p.config
    lines = [f"experiment {cfg.name} -> {cfg.out_dir}", f"  command: {cfg.command()}"]
    if p.objects:
        lines.append(f"  Skill 1 on {len(p.objects)} objects: {', '.join(p.objects)}")
    new = [j for j in p.runs if not j.reused]
    if new:
        j0 = new[0]
        done = sum(1 for j in new if _existing_iterations(j.dir) >= j.iterations)
        lines.append(f"  {len(new)} training runs ({done} finished), {j0.envs} envs x {j0.steps} steps/env "
                     f"({j0.iterations} iterations, {j0.iterations * j0.ppo.num_steps_per_env * j0.envs:,} env steps) "
                     f"each: {', '.join(j.key for j in new)}")
    for j in p.runs:
        if j.reused:
            lines.append(f"  reusing {j.dir} ({j.task}, {j.method}, seed {j.seed})")
    search = [e for e in p.evals if e.is_search]
    if len(p.evals) > len(search):
        lines.append(f"  {len(p.evals) - len(search)} evaluations x {len(paper.DEPLOY_OBJECTS)} objects, "
                     f"{cfg.eval_envs or cfg.envs} envs each")
    if search:
        lines.append(f"  best-fixed search: {len(search)} levels x {len(search[0].objects)} training objects, "
                     f"{cfg.search_envs} envs x {cfg.search_max_steps} steps each")
    if p.steps:
        lines.append(f"  {len(p.steps)} step responses ({cfg.step_envs} envs, {cfg.step_angle} rad)")
    parts = [f"{k} {_hms(est[k + '_s'])}" for k in ("grasp", "train", "eval") if est[k + "_s"] > 0]
    left = [j for j in new if _existing_iterations(j.dir) < j.iterations]
    if (cfg.parallel or 1) > 1 and new:
        lines.append(f"  {cfg.parallel} runs side by side, {cfg.threads} thread(s) each, one process per run")
    elif len(left) > 1 and (os.cpu_count() or 1) > 1:
        lines.append(f"  one run after another; --parallel {min(len(left), os.cpu_count() or 1)} trains that many at "
                     "once, sharing the cores (--calibrate measures the best layout)")
    lines.append(f"  expected wall time on this machine: ~{_hms(est['total_s'])}"
                 + (f" ({', '.join(parts)})" if parts else " (everything is done already)"))
    for k, v in est["sources"].items():
        lines.append(f"    speed {k}: {v}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines.append(f"    (current load average {load:.1f} on {os.cpu_count()} cores; not included: building the initial "
                 f"grasps of an object on first use, minutes per object, then cached)")
    return "\n".join(lines)

