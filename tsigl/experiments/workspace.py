"""A grasp's workspace: how far fixed-gain FTODG moves what it holds from each cached grasp, and what stops it.

Why: the goal ranges were shrunk until fixed gains reach them (docs/findings/goal-ranges.md), so the hand
barely moves the object in either skill (issue 39). Before goals or grasps are re-chosen, this measures
the room each grasp has, per direction, and names what bounds it.

Method (:func:`workspace`): per object one batched task (:class:`~tsigl.tasks.base.Task`, no autoreset)
with one env per (cached grasp, direction), driven by the task's fixed-gain FTODG policy (every action
``action``, 1 = K_max, through the method's filter, as ``tsigl eval --policy ftodg --ftodg-action`` drives
it). After ``settle_time`` holding the reset pose, the goal moves away from it at a slow constant rate
along one signed world axis: skill 2 moves X_d of the virtual frame (VF) along ±x, ±y, ±z; skill 3 turns
R_d about the world's ±x, ±y, ±z through the object's reset orientation. The goal is written into the
task's goal arrays before every control step (the task's own success logic would draw new goals). An env
*stops* at the first control step where

- the task's error (‖X_d − X_VF‖, or the angle between R_d and the object's rotation) exceeds ``lag``
  (default the task's δ: beyond it the hand no longer holds the goal within the success tolerance),
- a fingertip of the grasp has touched nothing for ``contact_steps`` control steps, or
- the object is dropped (the task's drop criterion).

Its ``reach`` is the largest displacement along the direction up to the stop (VF position, mm, or the
object's rotation about the axis, rad) and ``goal_at_stop`` the goal's distance then. What bounds it, in
this order:

- ``drop``;
- ``contact lost``, naming the finger;
- ``joint limit``: a grasping joint whose limit carries at least :data:`MIN_LIMIT_LOAD` (MuJoCo's
  joint-limit constraint force), the largest where several do, marked where the joint was already within
  ``limit_margin`` of that limit at the reset; every joint within it is listed with its load. A limit that
  carries load holds the finger back whichever way FTODG's own torque on the joint points;
- ``slip``: a fingertip moved more than ``slip`` in the object's frame since the reset, naming the finger
  (rolling of the tip moves it too, so the drift is kept for every stop);
- ``filter``: the method's gain filter kept less than :data:`FILTER_KEPT` of the gains asked for (their
  sum), on average over the last :data:`FILTER_WINDOW` control steps before the stop, *and* the same ramp
  with the filter off (:data:`NO_FILTER`) goes further, by more than a tenth of ``lag``: its rows held the
  motion back, not the hand. Every direction where the filter cut the gains so records
  ``reach_without_filter``; where that reach is no longer, the stop stays a stall;
- else ``stall``: the error grew with no limit loaded and the gains as asked, too weak against the springs,
  gravity and the contact forces.

Every direction also records ``filter_share``, the share of the ramp's control steps up to the stop in which
the filter changed the gains, and ``gains_kept``, that average share of the asked gains at the stop.

An env that follows the goal to ``distance`` is bounded by ``ramp end``, whatever is at a limit then. A
loaded limit at the stop is where the motion stopped, not proof that it alone stopped it.

By default the physics is not randomized and there is no observation or action noise or latency (a
nominal grasp's workspace, the same for every run); ``task_overrides`` (``--set``) change that.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from tsigl.control.ftodg import ftodg_terms
from tsigl.objects import object_label, resolve_objects
from tsigl.rotations import axis_angle_to_mat, mat_to_quat
from tsigl.tasks.base import END_TO_END_METHODS
from tsigl.tasks.grasp_screen import cached_grasp_index, task_grasps
from tsigl.tasks.registry import check_task_method, make_task, task_config
from tsigl.tasks.settings import CONTACT_ROW_ADDITIONS
from tsigl.tasks.success import rotation_angle

#: the six signed world axes, in the order of the tables
AXES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
_AXIS_VECTORS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
#: ramp rate and end per kind: slow against FTODG's response at K_max (the tracking lag from the joint
#: damping is ~0.05 mm at 4 mm/s), far beyond the goal ranges (grasp version 2: 9.5 mm, 0.22 rad)
RAMP_DEFAULTS = {"translation": (0.004, 0.03), "rotation": (0.1, 0.6)}
#: the least torque, N·m, that a joint's limit must carry to count as what bounds a direction: 2 % of a finger
#: motor's limit (0.7-2.4 N·m); a limit that the joint merely touches is listed, not named the bound
MIN_LIMIT_LOAD = 0.02
#: a stop is the filter's when it kept less than FILTER_KEPT of the asked gains over the FILTER_WINDOW control
#: steps before it. Measured on the spam can's version-2 grasps at K_max through the paper's filter: at the
#: +x stop it kept 0.98-1.0 of them, and the reach is the same without a filter (soft1); at the -y stop 0.90,
#: and without a filter the hand goes 2.2 mm further (11.8 against 9.7 mm)
FILTER_WINDOW, FILTER_KEPT = 5, 0.95
#: the task settings that turn every gain filter off, for the counterfactual ramp of a ``filter`` stop
NO_FILTER: dict[str, Any] = {"use_cbf": False, "cbf_rate": "control", "friction_mu": None, "contact_mu": None,
                             **CONTACT_ROW_ADDITIONS}
#: the nominal measurement: no physics randomization, noise or latency (overridable with task settings)
NOMINAL = {"randomize": False, "obs_noise_std": 0.0, "action_noise_std": 0.0, "obs_latency_max": 0,
           "action_latency_max": 0}


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3), rad, of rotation matrices (N, 3, 3)."""
    q = mat_to_quat(R)
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(s, q[:, 0])
    return v * np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 2.0)[:, None]


def _check(task: str, method: str, action: float, directions, speed, distance, lag, settle_time,
           contact_steps: int, limit_margin: float, slip: float) -> tuple[str, ...]:
    check_task_method(task, method)
    if method in END_TO_END_METHODS:
        raise ValueError(f"method {method!r} sets joint targets, not FTODG gains; the workspace is FTODG's")
    if not (isinstance(action, (int, float)) and -1.0 <= action <= 1.0):
        raise ValueError(f"action must lie in [-1, 1], got {action!r}")
    dirs = tuple(d.strip() for d in directions.split(",")) if isinstance(directions, str) else tuple(directions)
    bad = [d for d in dirs if d not in AXES]
    if not dirs or bad or len(set(dirs)) != len(dirs):
        raise ValueError(f"directions must be distinct names among {', '.join(AXES)}, got {','.join(dirs)!r}")
    for name, v in (("speed", speed), ("distance", distance), ("lag", lag)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    if not (isinstance(settle_time, (int, float)) and 0 <= settle_time < math.inf):
        raise ValueError(f"settle_time must be >= 0, got {settle_time!r}")
    if not isinstance(contact_steps, int) or contact_steps < 1:
        raise ValueError(f"contact_steps must be a positive integer, got {contact_steps!r}")
    if not 0 < limit_margin < 0.5:
        raise ValueError(f"limit_margin must lie in (0, 0.5), got {limit_margin!r}")
    if not slip > 0:
        raise ValueError(f"slip must be > 0, got {slip!r}")
    return dirs


def workspace(task: str, objects: str | tuple[str, ...] = "train", method: str = "tsigl", action: float = 1.0,
              directions: str | tuple[str, ...] = AXES, speed: float | None = None, distance: float | None = None,
              lag: float | None = None, settle_time: float = 0.5, contact_steps: int = 3,
              limit_margin: float = 0.02, slip: float = 0.005, progress: bool = False,
              **task_overrides: Any) -> dict[str, Any]:
    """Per object and cached grasp, the reach along each of ``directions`` and what bounds it (see the
    module docstring). ``speed`` (m/s or rad/s), ``distance`` (m or rad) and ``lag`` default per skill
    (:data:`RAMP_DEFAULTS`, the task's δ); ``limit_margin`` is a fraction of a joint's range (at least 0.01
    rad); ``slip`` is in m. The result holds reaches in mm (skill 2) or rad (skill 3)."""
    dirs = _check(task, method, action, directions, speed, distance, lag, settle_time, contact_steps,
                  limit_margin, slip)
    if "objects" in task_overrides or "n_envs" in task_overrides:
        raise ValueError("give the objects as objects=; the envs are one per grasp and direction")
    settings = {**NOMINAL, **task_overrides}
    base = task_config(task, method=method, **settings)  # validates the settings before anything runs
    if base.gains_per_finger == 0:
        raise ValueError(f"task {task!r} sets no gains (skill {base.skill!r}): its goal is to hold still")
    kind = "rotation" if base.skill == "reorient" else "translation"
    speed = speed or RAMP_DEFAULTS[kind][0]
    distance = distance or RAMP_DEFAULTS[kind][1]
    lag = lag or base.goals.delta
    names = resolve_objects(objects)
    scale, unit = (1.0, "rad") if kind == "rotation" else (1000.0, "mm")
    res: dict[str, Any] = {
        "task": task, "method": method, "action": float(action),
        "gain": (float(action) + 1) / 2 * base.k_upper, "gain_unit": "N" if kind == "rotation" else "N/m",
        "kind": kind, "unit": unit, "directions": list(dirs), "speed": speed * scale, "distance": distance * scale,
        "lag": lag * scale, "settle_time": settle_time, "contact_steps": contact_steps,
        "limit_margin": limit_margin, "slip_mm": slip * 1000, "task_settings": settings, "objects": {},
    }
    n_settle = int(round(settle_time / base.physics.control_dt))
    n_ramp = int(math.ceil(distance / (speed * base.physics.control_dt)))
    bar = tqdm(total=len(names) * (n_settle + n_ramp), unit="step", dynamic_ncols=True, disable=not progress)

    def measure(obj: str, directions: tuple[str, ...], extra: dict[str, Any] | None = None) -> dict[str, Any]:
        return _measure_object(task, method, obj, float(action), directions, kind, speed, distance, lag, n_settle,
                               n_ramp, contact_steps, limit_margin, slip, {**settings, **(extra or {})}, bar.update)

    with bar:
        for obj in names:
            bar.set_description(f"workspace {object_label(obj)}")
            res["objects"][obj] = out = measure(obj, dirs)
            if base.filter.use_cbf:
                def without_filter(directions, obj=obj):
                    bar.total += n_settle + n_ramp
                    return measure(obj, directions, NO_FILTER)

                _confirm_filter_bounds(out, dirs, without_filter, 0.1 * lag * scale)
    return res


def _confirm_filter_bounds(out: dict[str, Any], dirs: tuple[str, ...], without_filter, margin: float) -> None:
    """Keep an object's ``filter`` stops only where the same ramp without the filter (``without_filter``,
    called once with the directions that need it) goes further than ``margin`` (result units); the others are
    stalls. Every direction of those gets each grasp's ``reach_without_filter``."""
    flagged = tuple(d for d in dirs if any(g["directions"][d]["bound"] == "filter" for g in out["grasps"]))
    if not flagged:
        return
    free = {g["grasp"]: g["directions"] for g in without_filter(flagged)["grasps"]}
    for g in out["grasps"]:
        for d in flagged:
            x = g["directions"][d]
            x["reach_without_filter"] = free[g["grasp"]][d]["reach"]
            if x["bound"] == "filter" and not x["reach_without_filter"] > x["reach"] + margin:
                x["bound"] = "stall"
    out["summary"] = _summary(out["grasps"], dirs)


def _measure_object(task: str, method: str, obj: str, action: float, dirs: tuple[str, ...], kind: str,
                    speed: float, distance: float, lag: float, n_settle: int, n_ramp: int, contact_steps: int,
                    limit_margin: float, slip: float, settings: dict[str, Any], on_step) -> dict[str, Any]:
    probe = task_config(task, method=method, objects=(obj,), **settings)
    n_grasps = len(task_grasps(obj, probe))  # the grasps the task starts obj from
    D = len(dirs)
    cfg = task_config(task, method=method, objects=(obj,), n_envs=n_grasps * D, **settings)
    t = make_task(task, config=cfg, autoreset=False)
    try:
        t.reset()
        n = t.n
        # which cached grasp each env holds (the task spreads the pool evenly: each one D times)
        grasp = cached_grasp_index(t)
        d_idx = np.zeros(n, dtype=int)
        for k in np.unique(grasp):
            envs = np.flatnonzero(grasp == k)
            if len(envs) != D:
                raise RuntimeError(f"grasp {k} of {obj} got {len(envs)} envs, expected {D}")
            d_idx[envs] = np.arange(D)
        axes = np.array([_AXIS_VECTORS[dirs[j]] for j in d_idx], dtype=float)
        anchor_pos, anchor_rot = t.anchor_pos.copy(), t.anchor_rot.copy()
        sim, fingers = t.sim, t.fingers
        fi = sim.finger_indices(fingers)
        jidx = sim.finger_joint_index[fi]  # (F, n) HAND_JOINTS index or -1
        mask = jidx >= 0
        lo = np.where(mask, sim.jnt_range[np.where(mask, jidx, 0), 0], 0.0)
        hi = np.where(mask, sim.jnt_range[np.where(mask, jidx, 0), 1], 1.0)
        tol = np.maximum(limit_margin * (hi - lo), 0.01)
        hj = sim.hand.finger_joints
        joint_names = [[hj[f][k] if k < len(hj[f]) else "" for k in range(mask.shape[1])] for f in fingers]
        jids = np.array([[sim.base_model.joint(sim.hand.joint_name(j)).id if j else -1 for j in row]
                         for row in joint_names])

        def readings():
            r = sim.readout(fingers)
            x_vf = ftodg_terms(t.controller.hand_state(), cfg.ftodg).x_vf
            tips_obj = np.einsum("nji,nfj->nfi", r.obj_rot, r.tips - r.obj_pos[:, None, :])
            return r, x_vf, tips_obj

        r0, x_vf0, tips0 = readings()
        at_limit0 = _at_limit(r0.q, lo, hi, tol, mask)
        tan0 = contact_tangents(x_vf0, r0.tips, sim.tip_contacts(fingers))
        stopped = np.zeros(n, dtype=bool)
        stop_step = np.full(n, -1)
        best = np.full(n, -np.inf)
        rec: dict[str, np.ndarray] = {}
        untouched = np.zeros((n, len(fingers)), dtype=int)
        dropped = np.zeros(n, dtype=bool)
        # the filter's changes of the gains: in the last FILTER_WINDOW control steps, and over the ramp
        kept = np.ones((FILTER_WINDOW, n))
        ramp_changed, ramp_steps = np.zeros(n), np.zeros(n)
        actions = np.full((n, t.num_actions), action)
        dt = cfg.physics.control_dt
        steps_run = 0
        for step in range(n_settle + n_ramp):
            g = min(distance, speed * dt * (step - n_settle + 1)) if step >= n_settle else 0.0
            # kept apart from the task's goal arrays, which a success inside step() redraws at random
            goal_x = anchor_pos + (0.0 if kind == "rotation" else g) * axes
            goal_R = axis_angle_to_mat(axes, np.full(n, g if kind == "rotation" else 0.0)) @ anchor_rot
            t.x_d[:] = goal_x
            t.R_d[:] = goal_R
            out = t.step(actions)
            steps_run += 1
            on_step(1)
            r, x_vf, tips_obj = readings()
            if step == n_settle - 1:  # the grasp as it holds the reset pose, before the goal moves
                tan0 = contact_tangents(x_vf, r.tips, sim.tip_contacts(fingers))
            if kind == "rotation":
                disp = np.einsum("nk,nk->n", _rotvec(r.obj_rot @ np.swapaxes(anchor_rot, 1, 2)), axes)
                err = rotation_angle(goal_R, r.obj_rot)
            else:
                disp = np.einsum("nk,nk->n", x_vf - anchor_pos, axes)
                err = np.linalg.norm(goal_x - x_vf, axis=1)
            touching = sim.tip_contacts(fingers).touching
            untouched = np.where(touching, 0, untouched + 1)
            dropped |= np.asarray(out.info["drop"], dtype=bool)
            cut = np.asarray(out.info["cbf_changed"], dtype=bool)
            asked = t.asked_gains.reshape(n, -1).sum(1)
            kept[step % FILTER_WINDOW] = np.where(asked > 0, t.K.reshape(n, -1).sum(1) / np.maximum(asked, 1e-300), 1.0)
            if step >= n_settle:
                ramp_steps += ~stopped
                ramp_changed += cut & ~stopped
            lost = (untouched >= contact_steps).any(1)
            stop = ~stopped & (dropped | lost | ((err > lag) & (step >= n_settle)))
            best = np.where(stopped, best, np.maximum(best, disp))
            if stop.any():
                drift = np.linalg.norm(tips_obj - tips0, axis=2)
                _record(rec, stop, n, step=step, goal=g, disp=best, err=err, q=r.q, drop=dropped,
                        untouched=untouched >= contact_steps, drift=drift, load=_limit_loads(sim, stop, jids),
                        gains_kept=kept.mean(0), filter_share=ramp_changed / np.maximum(ramp_steps, 1))
                stop_step[stop] = step
                stopped |= stop
            if stopped.all():
                break
        on_step(n_settle + n_ramp - steps_run)
        # envs that followed to the ramp's end: recorded as they are at the end
        left = ~stopped
        if left.any():
            r, _, tips_obj = readings()
            _record(rec, left, n, step=steps_run - 1, goal=distance, disp=best, err=err, q=r.q, drop=dropped,
                    untouched=untouched >= contact_steps, drift=np.linalg.norm(tips_obj - tips0, axis=2),
                    load=_limit_loads(sim, left, jids), gains_kept=kept.mean(0),
                    filter_share=ramp_changed / np.maximum(ramp_steps, 1))
        scale = 1.0 if kind == "rotation" else 1000.0
        grasps: dict[int, dict[str, Any]] = {}
        for i in range(n):
            k = int(grasp[i])
            g_rec = grasps.setdefault(k, {"grasp": k, "reset_joint_margin": _nearest_limit(
                r0.q[i], lo, hi, mask, joint_names),
                "tan_theta": {f: _rounded(tan0[i, j]) for j, f in enumerate(fingers)},
                "tan_theta_max": _rounded(np.nanmax(tan0[i]) if np.isfinite(tan0[i]).any() else np.nan),
                "directions": {}})
            g_rec["directions"][dirs[d_idx[i]]] = _direction_result(
                i, rec, left[i], scale, dt, n_settle, lo, hi, tol, mask, joint_names, fingers, at_limit0[i], slip)
        rows = [grasps[k] for k in sorted(grasps)]
        return {"grasps": rows, "summary": _summary(rows, dirs), "grasp_summary": grasp_summary(rows)}
    finally:
        t.close()


def _at_limit(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N, F, n) +1 at the upper limit, -1 at the lower, 0 elsewhere (within ``tol`` of it, or beyond)."""
    up = (hi - q <= tol) & mask
    down = (q - lo <= tol) & mask
    return up.astype(int) - down.astype(int)


def _limit_loads(sim, which: np.ndarray, jids: np.ndarray) -> np.ndarray:
    """(N, F, n) torque, N·m, that each grasping joint's limit carries in the current state of the envs
    ``which`` (0 elsewhere): the joint-limit constraint forces of a forward pass on a copy of each env's data.
    A limit that carries load holds the finger back, whichever way FTODG's own torque on the joint points
    (the object, pressed by the other fingers, may be what drives the joint there)."""
    out = np.zeros((sim.n,) + jids.shape)
    for i in np.flatnonzero(which):
        m, d = sim.models[i], sim.data(int(i))
        mujoco.mj_forward(m, d)
        rows = np.flatnonzero(d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
        force = dict(zip(d.efc_id[rows].tolist(), np.abs(d.efc_force[rows]).tolist()))
        out[i] = [[force.get(int(j), 0.0) if j >= 0 else 0.0 for j in row] for row in jids]
    return out


def _record(rec: dict[str, np.ndarray], which: np.ndarray, n: int, **values) -> None:
    """Keep ``values`` (arrays with the env first, or scalars, the same for every env) of the envs ``which``."""
    for key, v in values.items():
        v = np.asarray(v, dtype=float) if np.ndim(v) else np.full(n, float(v))
        if key not in rec:
            rec[key] = np.full(v.shape, np.nan)
        rec[key][which] = v[which]


def _nearest_limit(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, mask: np.ndarray, names) -> dict[str, Any]:
    """The grasping joint nearest a limit in posture ``q`` (F, n): its name, the limit and the margin as a
    fraction of its range."""
    frac = np.where(mask, np.minimum(q - lo, hi - q) / (hi - lo), np.inf)
    f, k = np.unravel_index(np.argmin(frac), frac.shape)
    side = "high" if hi[f, k] - q[f, k] < q[f, k] - lo[f, k] else "low"
    return {"joint": names[f][k], "limit": side, "margin": round(float(frac[f, k]), 4)}


def _direction_result(i: int, rec, followed: bool, scale: float, dt: float, n_settle: int, lo, hi, tol, mask,
                      names, fingers, at_limit0: np.ndarray, slip: float) -> dict[str, Any]:
    """One env's reach, the goal then, the time of the stop and what bounds it."""
    q, load = rec["q"][i], rec["load"][i]
    lim = _at_limit(q, lo, hi, tol, mask)
    drift = rec["drift"][i]
    out: dict[str, Any] = {
        "reach": round(float(rec["disp"][i]) * scale, 4), "goal_at_stop": round(float(rec["goal"][i]) * scale, 4),
        "error_at_stop": round(float(rec["err"][i]) * scale, 4),
        "time": round((int(rec["step"][i]) + 1 - n_settle) * dt, 3),
        "tip_drift_mm": {f: round(float(drift[j]) * 1000, 2) for j, f in enumerate(fingers)},
        "filter_share": round(float(rec["filter_share"][i]), 3), "gains_kept": round(float(rec["gains_kept"][i]), 3),
    }
    joints = [{"joint": names[f][k], "limit": "high" if lim[f, k] > 0 else "low", "q": round(float(q[f, k]), 4),
               "range": [round(float(lo[f, k]), 4), round(float(hi[f, k]), 4)],
               "since_reset": bool(at_limit0[f, k] == lim[f, k]), "load": round(float(load[f, k]), 4)}
              for f, k in zip(*np.nonzero(lim))]
    out["joints_at_limit"] = joints
    lost = [f for j, f in enumerate(fingers) if rec["untouched"][i][j] > 0]
    slipped = [f for j, f in enumerate(fingers) if drift[j] > slip]
    if followed:  # what is at a limit at the ramp's end did not stop it
        out["bound"] = "ramp end"
    elif rec["drop"][i] > 0:
        out["bound"] = "drop"
    elif lost:
        out["bound"], out["finger"] = "contact lost", lost[0]
    elif any(j["load"] >= MIN_LIMIT_LOAD for j in joints):
        worst = max(joints, key=lambda j: j["load"])  # the limit that carries the largest torque
        out["bound"], out["joint"] = "joint limit", f"{worst['joint']} {worst['limit']}"
        out["since_reset"] = worst["since_reset"]
    elif slipped:
        out["bound"], out["finger"] = "slip", slipped[int(np.argmax([drift[fingers.index(f)] for f in slipped]))]
    elif rec["gains_kept"][i] < FILTER_KEPT:
        out["bound"] = "filter"
    else:
        out["bound"] = "stall"
    return out


def bound_label(d: dict[str, Any]) -> str:
    """What bounds one direction, in a few words: "THJ4 high", "THJ4 high (at reset)", "contact lost ff",
    "slip th", "drop", "filter", "stall" or "ramp end"."""
    if d["bound"] == "joint limit":
        return d["joint"] + (" (at reset)" if d.get("since_reset") else "")
    if d["bound"] in ("contact lost", "slip"):
        return f"{d['bound']} {d['finger']}"
    return d["bound"]


def contact_tangents(x_vf: np.ndarray, tips: np.ndarray, contacts) -> np.ndarray:
    """(N, F) tan θ per fingertip, where θ is the angle between the direction from the tip to the VF, along
    which FTODG's grasp term pushes it, and the contact normal it senses (``contacts``, a
    :meth:`BatchSim.tip_contacts` result): the grasp force's tangential/normal ratio whatever the gains. At
    tan θ near the tips' friction the grasp alone is close to slipping. NaN where a tip touches nothing."""
    d = x_vf[:, None, :] - tips
    d /= np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    cos = np.clip((d * contacts.normal).sum(-1), -1.0, 1.0)
    return np.where(contacts.touching, np.tan(np.arccos(cos)), np.nan)


def _rounded(v: float) -> float | None:
    return None if not np.isfinite(v) else round(float(v), 3)


def grasp_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Over an object's grasps: the reset joint margin (nearest limit, fraction of its range) median and
    smallest, the joints nearest a limit (grasps each), and tan θ_max median and largest."""
    margins = np.array([g["reset_joint_margin"]["margin"] for g in rows])
    joints: dict[str, int] = {}
    for g in rows:
        j = g["reset_joint_margin"]
        key = f"{j['joint']} {j['limit']}"
        joints[key] = joints.get(key, 0) + 1
    tans = np.array([np.nan if g["tan_theta_max"] is None else g["tan_theta_max"] for g in rows])
    ok = np.isfinite(tans)
    return {"grasps": len(rows), "median_joint_margin": round(float(np.median(margins)), 4),
            "min_joint_margin": round(float(margins.min()), 4),
            "nearest_joints": dict(sorted(joints.items(), key=lambda kv: (-kv[1], kv[0]))),
            "median_tan_theta_max": _rounded(np.median(tans[ok])) if ok.any() else None,
            "max_tan_theta_max": _rounded(tans[ok].max()) if ok.any() else None}


def _summary(rows: list[dict[str, Any]], dirs: tuple[str, ...]) -> dict[str, Any]:
    """Per direction over the grasps: median, smallest and largest reach, and how often each bound occurs."""
    out = {}
    for d in dirs:
        vals = np.array([g["directions"][d]["reach"] for g in rows])
        bounds: dict[str, int] = {}
        for g in rows:
            label = bound_label(g["directions"][d])
            bounds[label] = bounds.get(label, 0) + 1
        out[d] = {"median_reach": round(float(np.median(vals)), 4), "min_reach": round(float(vals.min()), 4),
                  "max_reach": round(float(vals.max()), 4),
                  "bounds": dict(sorted(bounds.items(), key=lambda kv: (-kv[1], kv[0])))}
    return out


def markdown(res: dict[str, Any]) -> str:
    """The result as tables: per object, each direction's median reach over the grasps (smallest-largest)
    and what bounds it (grasps per bound); then per object and grasp, each direction's reach and bound."""
    u = res["unit"]
    dirs = res["directions"]
    lines = [f"{res['task']}, {res['method']}, action {res['action']:g} (gain {res['gain']:g} {res['gain_unit']}); "
             f"goal ramped at {res['speed']:g} {u}/s to {res['distance']:g} {u}, stop at an error > {res['lag']:g} {u}",
             "", f"| object | direction | reach, {u}: median (min-max) | bounded by (grasps) |", "|---|---|---|---|"]
    for obj, o in res["objects"].items():
        for d in dirs:
            s = o["summary"][d]
            bounds = ", ".join(f"{k} {v}" for k, v in s["bounds"].items())
            lines.append(f"| {object_label(obj)} | {d} | {s['median_reach']:.3g} ({s['min_reach']:.3g}-"
                         f"{s['max_reach']:.3g}) | {bounds} |")
    lines += ["", "| object | grasps | joint margin at reset: median (min), fraction of range | nearest a limit "
              "(grasps) | tan θ_max: median (max) |", "|---|---|---|---|---|"]
    for obj, o in res["objects"].items():
        gsum = o["grasp_summary"]
        tan = ("-" if gsum["median_tan_theta_max"] is None
               else f"{gsum['median_tan_theta_max']:.2f} ({gsum['max_tan_theta_max']:.2f})")
        near = ", ".join(f"{k} {v}" for k, v in gsum["nearest_joints"].items())
        lines.append(f"| {object_label(obj)} | {gsum['grasps']} | {gsum['median_joint_margin']:.3f} "
                     f"({gsum['min_joint_margin']:.3f}) | {near} | {tan} |")
    lines += ["", "| object | grasp | " + " | ".join(dirs) + " |", "|---|---|" + "---|" * len(dirs)]
    for obj, o in res["objects"].items():
        for g in o["grasps"]:
            cells = [f"{g['directions'][d]['reach']:.3g} {bound_label(g['directions'][d])}" for d in dirs]
            lines.append(f"| {object_label(obj)} | {g['grasp']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["AXES", "MIN_LIMIT_LOAD", "NOMINAL", "RAMP_DEFAULTS", "bound_label", "contact_tangents", "grasp_summary",
           "markdown", "workspace"]
