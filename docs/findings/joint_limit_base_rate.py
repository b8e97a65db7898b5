"""Forensics probe: is a joint at its limit (or a torque at its limit) more common before a drop than anywhere else?

In the stress runs of ``tsigl-safe`` outside the paper's gain range (``--set k_max=8000``, bang-bang gains,
the cube) 7 of the 9 drops had a joint sitting at its limit through the whole 0.5 s window before the drop
(docs/findings/safe-filter.md, "Outside the paper's gain range"). That is evidence only against a base rate:
how often does a joint sit at its limit for a whole window where nothing drops? This probe runs the same
task and policy as ``tsigl stress`` (same seeds, same policy streams), records after every control step,
before any reset, which of the task's finger joints lie within the forensics' limit tolerance (about 1°),
and compares the 10-step windows that end in a drop with every other complete window.

``--condition torque-saturation`` asks the same of the motors: per control step, which finger joints' commanded
torque exceeded its limit (the simulator clips it) at any of the step's physics steps. That is the forensics'
``torque_saturation`` flag, the most common primary cause of the drops of a learnt wide-range policy's
sampled actions (``tsigl stress --policy sample:RUN``). A trained run's policy (``run:PATH``,
``sample:PATH``) runs on the task settings it trained with, as in ``tsigl stress``; ``--set KEY=VALUE``
overrides a task setting (``contact_decay=0.1``, say).

    MUJOCO_GL=egl .venv/bin/python docs/findings/joint_limit_base_rate.py --seeds 1,2,3 \
        [--object cube] [--policy bang-bang] [--method tsigl-safe] [--k-max 8000] [--envs 16] [--steps 435] \
        [--condition joint-limit] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tsigl.experiments.catalog import parse_seeds
from tsigl.experiments.forensics import DEFAULT_WINDOW, LIMIT_TOL
from tsigl.experiments.stress import _policy_seed, make_policy, parse_policy
from tsigl.hand import constants as C
from tsigl.objects import resolve_objects
from tsigl.overrides import parse_overrides
from tsigl.rl.train import trained_task_settings
from tsigl.tasks.base import TaskConfig
from tsigl.tasks.registry import check_task_method, make_task, task_config

#: Task settings --set may not name, and what names them instead.
FIXED: dict[str, str] = {"k_max": "use --k-max", "threads": "the probe runs on one thread", "seed": "use --seeds",
                         "objects": "use --object", "n_envs": "use --envs", "method": "use --method",
                         "randomize": "stress runs randomized"}

#: What the probe counts per control step and finger joint; the text of each for the tables.
CONDITIONS: dict[str, str] = {"joint-limit": "a joint at its limit",
                              "torque-saturation": "a joint's torque clipped at its limit"}


def attach(t, cols: np.ndarray, condition: str) -> list[np.ndarray]:
    """Hook task ``t`` so that every control step appends (N, J) flags of ``condition`` for the hand joints
    ``cols`` (indices into the hand's joints) to the returned list, before any autoreset."""
    adr = t.sim.hand_qpos_adr[cols]
    lo, hi = t.sim.jnt_range[cols, 0], t.sim.jnt_range[cols, 1]
    act, limit = t.sim.actuator_ids[cols], t.sim.torque_limit[cols]
    flags: list[np.ndarray] = []
    clipped = np.zeros((t.n, len(cols)), bool)  # this control step's physics steps so far
    finish, control = t._finish_step, t.sim.control_fn

    def recording_control(sim):
        ctrl = control(sim)  # before the simulator clips it
        clipped[:] |= np.abs(ctrl[:, act]) > limit * (1 + 1e-9)
        return ctrl

    def recording_finish(*args, **kwargs):
        if condition == "joint-limit":
            q = t.sim.qpos[:, adr]  # after the step's physics
            flags.append((q - lo < LIMIT_TOL) | (hi - q < LIMIT_TOL))
        else:
            flags.append(clipped.copy())
            clipped[:] = False
        return finish(*args, **kwargs)

    t._finish_step = recording_finish
    t.sim.control_fn = recording_control
    return flags


def record(method: str, policy: str, obj: str, envs: int, steps: int, seed: int, k_max: float,
           condition: str = "joint-limit", settings: dict | None = None):
    """Per control step (T, N, J) flags of ``condition``, (T, N) drop and done flags, and the joint names."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; valid conditions: {', '.join(CONDITIONS)}")
    cfg = task_config("skill2-reposition", method=method, n_envs=envs, seed=seed, objects=(obj,), threads=1,
                      randomize=True, **{"k_max": k_max, **(settings or {})})
    t = make_task("skill2-reposition", config=cfg)
    names = [j for f in cfg.fingers for j in C.FINGER_JOINTS[f]]
    flags = attach(t, np.array([C.HAND_JOINTS.index(j) for j in names]), condition)
    pol = make_policy(policy, t, seed=_policy_seed(seed, obj))
    obs = t.reset()
    drops, dones = [], []
    for _ in range(steps):
        r = t.step(pol(obs))
        drops.append(r.info["drop"].copy())
        dones.append(r.terminated | r.truncated)
        obs = r.obs
    t.close()
    return np.array(flags), np.array(drops), np.array(dones), names


def windows(at: np.ndarray, drop: np.ndarray, done: np.ndarray, w: int):
    """(at the window's first step (M, J), through the whole window (M, J), at any step of it (M, J),
    ends-in-drop (M,)) over every window of ``w`` steps inside one episode: a window
    ending at step t holds steps t-w+1..t, none of t-w+1..t-1 ended an episode, and t ends in a drop or
    not at all (a time-out or a finished episode at t is left out)."""
    T = len(at)
    first, stand, anywhere, is_drop = [], [], [], []
    for t in range(w - 1, T):
        inside = ~done[t - w + 1:t].any(0)
        keep = inside & (drop[t] | ~done[t])
        first.append(at[t - w + 1][keep])
        stand.append(at[t - w + 1:t + 1].all(0)[keep])
        anywhere.append(at[t - w + 1:t + 1].any(0)[keep])
        is_drop.append(drop[t][keep])
    return np.concatenate(first), np.concatenate(stand), np.concatenate(anywhere), np.concatenate(is_drop)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--object", default="cube")
    ap.add_argument("--policy", default="bang-bang", help="a tsigl stress policy (random, bang-bang, kmax, ...)")
    ap.add_argument("--method", default="tsigl-safe")
    ap.add_argument("--k-max", type=float, default=8000.0)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=435)
    ap.add_argument("--condition", default="joint-limit", choices=tuple(CONDITIONS))
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a task setting (repeatable), as tsigl stress --set")
    a = ap.parse_args()
    try:
        seeds = parse_seeds(a.seeds)
        check_task_method("skill2-reposition", a.method)
        (obj,) = resolve_objects(a.object)
        kind, run = parse_policy(a.policy)
        settings = {}
        if run is not None:  # the task the policy learnt, as tsigl stress runs it
            settings = trained_task_settings(json.loads((Path(run) / "config.json").read_text()),
                                             "skill2-reposition", a.method)
            settings.pop("k_max", None)  # --k-max names it
        settings.update(parse_overrides(TaskConfig, a.sets, "task", fixed=FIXED))
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(str(e)) from None
    if not (np.isfinite(a.k_max) and a.k_max > 0) or a.envs < 1 or a.steps <= DEFAULT_WINDOW:
        raise SystemExit(f"--k-max must be > 0, --envs >= 1 and --steps > {DEFAULT_WINDOW}")
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for seed in seeds:
        at, drop, done, names = record(a.method, a.policy, obj, a.envs, a.steps, seed, a.k_max, a.condition,
                                       settings)
        parts.append(windows(at, drop, done, DEFAULT_WINDOW))
        print(f"seed {seed}: {int(drop.sum())} drops, {len(parts[-1][3])} windows", flush=True)
    first, stand, anywhere, is_drop = (np.concatenate(x) for x in zip(*parts))
    what = CONDITIONS[a.condition]
    rule = (f"a joint counts when it lies within {LIMIT_TOL} rad of a limit" if a.condition == "joint-limit"
            else "a joint counts in a control step where its commanded torque exceeded its limit at a physics step")
    print(f"\n{a.method}, {a.policy}, {obj}, K_max {a.k_max:g}, {a.envs} envs x {a.steps} steps, seeds {a.seeds}"
          f"{', ' + ', '.join(f'{k}={v}' for k, v in settings.items()) if settings else ''}; "
          f"windows of {DEFAULT_WINDOW} control steps; {rule}\n")
    print(f"| windows | count | {what} at the window's first step | {what} through all of it "
          "| at any step of it |")
    print("|---|---|---|---|---|")
    for label, m in (("ending in a drop", is_drop), ("every other", ~is_drop)):
        n = int(m.sum())
        cells = [f"{int(x[m].any(1).sum())} ({x[m].any(1).mean() if n else float('nan'):.1%})"
                 for x in (first, stand, anywhere)]
        print(f"| {label} | {n} | {' | '.join(cells)} |")
    print("\n| joint | drop windows: first step / through | other windows: first step / through |\n|---|---|---|")
    for j, name in enumerate(names):
        nf, ns = int(first[is_drop, j].sum()), int(stand[is_drop, j].sum())
        of, os_ = float(first[~is_drop, j].mean()), float(stand[~is_drop, j].mean())
        if nf or of > 0.01:
            print(f"| {name} | {nf} / {ns} of {int(is_drop.sum())} | {of:.1%} / {os_:.1%} |")


if __name__ == "__main__":
    main()
