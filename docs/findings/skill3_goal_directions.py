"""Skill 3 diagnostic: fixed-gain FTODG on one object, one goal rotation about each of six fixed axes.

Prints, every 0.5 s, each env's angle to its goal; at the start, the net moment the commanded
reorientation forces exert about the object (does the control law push the right way?); and at the end,
how close the fingers' joints are to their limits (can the fingers go on?). Goals never time out here.

    MUJOCO_GL=egl .venv/bin/python docs/findings/skill3_goal_directions.py [--object tuna_can] [--angle 0.2]
        [--action 1.0] [--set KEY=VALUE ...]

``--set`` overrides a task setting (tsigl.tasks.base.TaskConfig), e.g. ``--set joint_stiffness=0``.

``--action`` is the fixed policy action in [-1, 1] (1: every gain at K_max, 0: mid gains).
"""

from __future__ import annotations

import argparse

import numpy as np

from tsigl.control.ftodg import orientation_tip_forces
from tsigl.objects import resolve_objects
from tsigl.rotations import axis_angle_to_mat
from tsigl.overrides import parse_overrides
from tsigl.tasks.base import TaskConfig, rotation_angle
from tsigl.tasks.registry import make_task, task_config

AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="tuna_can")
    ap.add_argument("--angle", type=float, default=0.2, help="goal rotation, rad")
    ap.add_argument("--action", type=float, default=1.0, help="fixed action in [-1, 1]")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task setting override")
    args = ap.parse_args()
    if not (-1 <= args.action <= 1 and 0 < args.angle <= np.pi and args.seconds > 0):
        ap.error("need --action in [-1, 1], --angle in (0, pi], --seconds > 0")
    try:
        objects = resolve_objects(args.object)
        overrides = parse_overrides(TaskConfig, args.set, "task", {"objects": "use --object"})
    except ValueError as exc:
        ap.error(str(exc))
    n = len(AXES)
    cfg = task_config("skill3-reorient", n_envs=n, seed=1, objects=objects, randomize=False,
                      obs_noise_std=0.0, action_noise_std=0.0, goal_time=1e6, threads=1,
                      **overrides)
    task = make_task("skill3-reorient", config=cfg)
    task.reset()
    task.R_d[:] = axis_angle_to_mat(AXES, np.full(n, args.angle)) @ task.anchor_rot
    state, terms = task._terms()
    k = (args.action + 1) / 2 * cfg.k_upper
    gains = np.full((n, task.F, 3), k)
    f_n, f_t = orientation_tip_forces(gains, gains, terms.l_n, terms.l_t, terms.omega_n, terms.omega_t)
    moment = np.cross(state.tips - state.obj_pos[:, None], f_n + f_t).sum(1)
    print(f"{args.object}, goals {args.angle} rad, gains {k:.1f} N; at the grasp, {near_limits(task)}")
    for e in range(n):
        cos = moment[e] @ AXES[e] / max(np.linalg.norm(moment[e]), 1e-12)
        print(f"  axis {AXES[e].astype(int).tolist()}: commanded moment {np.round(moment[e], 3).tolist()} N·m, "
              f"cos to the goal axis {cos:+.2f}")
    a = np.full((n, task.num_actions), args.action)
    steps = int(round(args.seconds / cfg.physics.control_dt))
    for i in range(steps + 1):
        if i % int(round(0.5 / cfg.physics.control_dt)) == 0:
            st = task.controller.hand_state()
            print(f"t = {i * cfg.physics.control_dt:3.1f} s  angle to goal {np.round(rotation_angle(task.R_d, st.obj_rot), 3)}")
        if i < steps:
            r = task.step(a)
            if r.info["success"].any():  # a reached goal is replaced: put this one back
                done = np.flatnonzero(r.info["success"])
                print(f"  goal reached by env(s) {done.tolist()} (then kept)")
                task.R_d[done] = axis_angle_to_mat(AXES[done], np.full(len(done), args.angle)) @ task.anchor_rot[done]
    print("at the end,", near_limits(task))
    task.close()


def near_limits(task) -> str:
    """How many of each env's finger joints are within 10 % of their range from a limit."""
    q = task.sim.readout(task.fingers).q[:, task._jmask]
    frac = (q - task._jlo) / (task._jhi - task._jlo)
    near = np.minimum(frac, 1 - frac) < 0.1
    return f"joints within 10 % of their range from a limit, per env: {near.sum(1).tolist()} of {q.shape[1]}"


if __name__ == "__main__":
    main()
