"""Drop forensics: why did the object leave the hand?

The task only sees that some fingertip ended up too far from the object. To say *why*, a
:class:`DropRecorder` hooks a :class:`tsigl.tasks.base.Task`'s simulator and keeps, per env, the last
``window`` control steps (10 = 0.5 s at 20 Hz): the full integration state at the start of every control
step, the commanded (unclipped) torques of every physics step, the gains the controller held and the goals.
When an env drops, :meth:`DropRecorder.replay` runs its window again in one plain ``MjData`` with that env's
randomized model, checks that the replay reproduces the recorded states and the drop, and reads at every
physics step what the task never looks at: the real contact forces (``mj_contactForce``), the slip speed at
each contact, joint limits, the object's rotation about the line through two contacts and the CBF's
commanded force model. :func:`classify` turns that evidence into causes; it is a pure function of the
evidence dict, so it can be tested on hand-built records.
"""

from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np

from tsigl.control.cbf import grasp_force_rows, static_tip_forces
from tsigl.control.ftodg import HandState, ftodg_terms
from tsigl.hand import constants as C
from tsigl.hand.description import HandDescription
from tsigl.rotations import quat_to_mat
from tsigl.tasks.methods import END_TO_END_METHODS

#: Control steps kept per env: 10 × 50 ms = the 0.5 s before a drop.
DEFAULT_WINDOW: int = 10
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION

# ---- classification thresholds (why each value: see the comment beside it) ---------------------------
#: A finger touches the object when its contacts carry more than this normal force, N. Well below the
#: band's F_min (4 N) and above the solver's noise on a grazing contact.
CONTACT_N: float = 0.05
#: Tangential force over μ × normal force at which a contact counts as on its friction cone. MuJoCo's soft
#: contacts reach the cone only while they slide; 0.95 leaves room for the regularisation.
SLIP_RATIO: float = 0.95
#: Tangential speed of the object over the fingertip at the contact point that counts as sliding, m/s.
#: A held grasp creeps at well under 1 mm/s; 5 mm/s moves a contact 0.25 mm per control step.
SLIP_SPEED: float = 0.005
#: Joint-limit proximity, rad (about 1°): the limit constraint of MuJoCo acts within its margin.
LIMIT_TOL: float = 0.017
#: Rotation rate of the object about the line through two contacts that counts as pivoting, rad/s, when
#: at least :data:`PIVOT_ALIGN` of the object's angular velocity lies along that line.
PIVOT_RATE: float = 1.0
PIVOT_ALIGN: float = 0.9
#: CBF slack ε above which the band counts as infeasible, N.
EPS_TOL: float = 1e-6
#: How far the commanded force model may leave [F_min, F_max] between filter calls before it counts, N.
BAND_TOL: float = 0.05
#: A finger counts as having lost contact after this many physics steps below :data:`CONTACT_N`.
LOST_STEPS: int = 3
#: A contact lost within this many control steps of a new goal (or a reset) counts as lost "right after"
#: it: 5 steps = 0.25 s, longer than the action filter's and the latency's settling (2-3 steps).
TRANSIENT_STEPS: int = 5

#: The commanded tip force's tangential/(μ normal) about the measured contact normal is capped at this
#: (a tip that pulls away gets it): the evidence stays finite.
CMD_RATIO_CAP: float = 99.0

#: Every cause :func:`classify` can give, in the order that breaks ties of onset time.
CAUSES: tuple[str, ...] = ("band_infeasible", "torque_saturation", "joint_limit", "band_exit", "cmd_outside_cone",
                           "slip", "pivot", "contact_lost_after_reset", "contact_lost_after_goal")


def _finger_tables(model: mujoco.MjModel, fingers: tuple[str, ...], hand: HandDescription) -> dict[str, Any]:
    """Per finger of ``hand``: joint ids (padded to its most joints of a finger), dof and qpos addresses, tip
    site, actuators; and the finger (index) of every geom, -1 for geoms of no grasp finger."""
    nj = hand.max_finger_joints
    F = len(fingers)
    mask = np.zeros((F, nj), dtype=bool)
    jid = np.zeros((F, nj), dtype=int)
    act = np.zeros((F, nj), dtype=int)
    for fi, f in enumerate(fingers):
        for k, j in enumerate(hand.finger_joints[f]):
            mask[fi, k] = True
            jid[fi, k] = model.joint(hand.joint_name(j)).id
            act[fi, k] = model.actuator(hand.actuator_name(j)).id
    geom_finger = -np.ones(model.ngeom, dtype=int)
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        for fi, f in enumerate(fingers):
            if body in hand.finger_bodies[f]:
                geom_finger[g] = fi
    return {"mask": mask, "jid": jid, "dof": model.jnt_dofadr[jid], "qadr": model.jnt_qposadr[jid],
            "act": act, "sites": np.array([model.site(hand.tip_sites[f]).id for f in fingers]),
            "geom_finger": geom_finger, "obj_geom": model.geom(C.OBJECT_GEOM).id,
            "obj_body": model.body(C.OBJECT_BODY).id,
            "obj_qadr": int(model.jnt_qposadr[model.joint(C.OBJECT_JOINT).id])}


class DropRecorder:
    """Keeps the last ``window`` control steps of every env of ``task`` and explains its drops.

    It wraps ``task.sim.step`` (the state before and after every control step) and ``task.sim.control_fn``
    (the unclipped torques and the held gains of every physics step); the task itself is not changed. Call
    :meth:`after_step` with every :class:`StepResult`'s info, right after ``task.step``: it returns the
    evidence of the envs that dropped in that step, each replayed and classified.
    """

    def __init__(self, task, window: int = DEFAULT_WINDOW, counterfactual: bool = False):
        if not isinstance(window, int) or window < 1:
            raise ValueError(f"window must be a positive integer, got {window!r}")
        self.task, self.sim = task, task.sim
        cfg = task.config
        self.W, self.S, n = window, cfg.substeps, task.n
        self.fingers = tuple(task.fingers)
        # gains per finger the policy sets; none for the end-to-end methods, whose actions are joint targets
        self.G = 0 if cfg.method in END_TO_END_METHODS else cfg.gains_per_finger
        # the simulator keeps each env's state in the rows of one of its batches (one per MjData layout);
        # reading them directly costs one copy per control step instead of an MjData copy per env
        self._where = [(g, int(np.searchsorted(g.ids, i))) for i in range(n)
                       for g in self.sim._groups if i in g.ids]
        nstate = mujoco.mj_stateSize(self.sim.models[0], _INTEGRATION)
        self.start_state = np.zeros((window, n, nstate))
        self.end_state = np.zeros((n, nstate))
        self.ctrl = np.zeros((window, self.S, n, self.sim.nu))
        self.gains = np.zeros((window, self.S, n, len(self.fingers), max(self.G, 1)))
        self.k_rl = np.zeros((window, n, len(self.fingers), max(self.G, 1)))  # the policy's gains, unfiltered
        #: also run :func:`tsigl.experiments.counterfactual.goal_step_counterfactual` for every drop
        self.counterfactual = counterfactual
        self.x_d = np.zeros((window, n, 3))
        self.R_d = np.tile(np.eye(3), (window, n, 1, 1))
        self.eps = np.zeros((window, n))
        self.goal_age = np.zeros((window, n), dtype=int)  # control steps under the step's goal, it included
        self.reset_age = np.zeros((window, n), dtype=int)
        self.k = 0  # control steps recorded so far
        self._sub = 0
        self.ep_start = np.zeros(n, dtype=int)  # first control step (index k) of each env's episode
        self.since_goal = np.zeros(n, dtype=int)
        self.since_reset = np.zeros(n, dtype=int)
        self.goal_switched = np.zeros(n, dtype=bool)
        self._fields = self.sim.PER_ENV_MODEL_FIELDS
        self._snap = [self._model_fields(i) for i in range(n)]
        self._tables: dict[int, dict[str, Any]] = {}
        self._step, self._control = self.sim.step, self.sim.control_fn
        self.sim.step = self._hooked_step
        if self._control is not None:
            self.sim.control_fn = self._hooked_control

    def close(self) -> None:
        """Take the hooks off the simulator."""
        self.sim.step = self._step
        self.sim.control_fn = self._control

    # ---- recording -----------------------------------------------------------------------------
    def _model_fields(self, i: int) -> dict[str, np.ndarray]:
        # an episode's randomized physics: the reset at its end redraws them before a replay could run
        return {f: getattr(self.sim.models[i], f).copy() for f in self._fields}

    def _rows(self) -> np.ndarray:
        return np.stack([g.batch.state[j] for g, j in self._where])

    def _hooked_step(self, nsteps: int = 1, ctrl=None) -> None:
        if nsteps != self.S:
            raise ValueError(f"DropRecorder records whole control steps of {self.S} physics steps, got {nsteps}")
        s = self.k % self.W
        self.start_state[s] = self._rows()
        # FTODG's targets (the ramped VF target of tsigl-safe); a joint PD has none: the task's goal then
        c = self.task.controller
        x_d, R_d = getattr(c, "x_d", self.task.x_d), getattr(c, "R_d", self.task.R_d)
        if x_d is not None:
            self.x_d[s] = x_d
        if R_d is not None:
            self.R_d[s] = R_d
        if self.G and getattr(self.task, "_k_rl", None) is not None:
            self.k_rl[s] = self.task._k_rl
        self.goal_age[s] = self.since_goal + 1
        self.reset_age[s] = self.since_reset + 1
        self._sub = 0
        self._step(nsteps, ctrl)
        self.end_state[:] = self._rows()
        self.k += 1

    def _hooked_control(self, sim) -> np.ndarray:
        u = self._control(sim)
        s = self.k % self.W
        if self._sub < self.S:
            self.ctrl[s, self._sub] = u
            if self.G:
                c = self.task.controller
                k = c.P if self.G == 3 else np.concatenate((c.O_n, c.O_t), axis=-1)
                self.gains[s, self._sub] = k
        self._sub += 1
        return u

    def after_step(self, info: dict[str, Any], done: np.ndarray) -> list[dict[str, Any]]:
        """Book-keeping after ``task.step``; the evidence (see :meth:`replay`) of every env that dropped."""
        s = (self.k - 1) % self.W
        self.eps[s] = info.get("cbf_eps", 0.0)
        self.since_goal += 1
        self.since_reset += 1
        out = [self.replay(int(i)) for i in np.flatnonzero(info["drop"])]
        new_goal = np.asarray(info["success"], dtype=bool) & ~done
        self.since_goal[new_goal] = 0
        self.goal_switched |= new_goal
        for i in np.flatnonzero(done):
            self.since_goal[i] = self.since_reset[i] = 0
            self.goal_switched[i] = False
            self.ep_start[i] = self.k
            self._snap[i] = self._model_fields(i)
        return out

    # ---- replay --------------------------------------------------------------------------------
    def _tables_for(self, model: mujoco.MjModel) -> dict[str, Any]:
        key = (model.ngeom, model.nmesh)
        if key not in self._tables:
            self._tables[key] = _finger_tables(model, self.fingers, self.sim.hand)
        return self._tables[key]

    def replay(self, i: int) -> dict[str, Any]:
        """Replay env ``i``'s recorded window (after its last reset) and return the evidence with its
        classification (:func:`classify`). ``replay_error`` is the largest |qpos| difference between the
        replay and the recorded states; ``reproduces_drop`` whether the replay ends in the drop."""
        task, cfg = self.task, self.task.config
        first = max(int(self.ep_start[i]), self.k - self.W)
        steps = list(range(first, self.k))
        model = copy.deepcopy(self.sim.models[i])
        for f, v in self._snap[i].items():
            getattr(model, f)[...] = v
        d = mujoco.MjData(model)
        tb = self._tables_for(model)
        mujoco.mj_setState(model, d, self.start_state[first % self.W, i], _INTEGRATION)
        F, T = len(self.fingers), len(steps) * self.S
        rec = contact_record(T, F)
        rec.update(band_p=np.zeros((T, F)), saturated=np.zeros((T, F), bool), at_limit=np.zeros((T, F), bool),
                   reach=np.zeros(T), control=np.zeros(T, int), filter_step=np.zeros(T, bool))
        sat_joint: dict[int, str] = {}
        lim_joint: dict[int, str] = {}
        lo, hi = model.jnt_range[tb["jid"], 0], model.jnt_range[tb["jid"], 1]
        limits = self.sim.torque_limit
        err, t = 0.0, 0
        physics_rate = cfg.filter.cbf_rate == "physics" and task.cbf is not None
        hand = self.sim.hand
        names = [[hand.finger_joints[f][k] if tb["mask"][fi, k] else "" for k in range(hand.max_finger_joints)]
                 for fi, f in enumerate(self.fingers)]
        for c_i, c in enumerate(steps):
            s = c % self.W
            err = max(err, float(np.abs(d.qpos - self._qpos_of(model, self.start_state[s, i])).max()))
            for sub in range(self.S):
                mujoco.mj_kinematics(model, d)
                mujoco.mj_comPos(model, d)
                state = self._hand_state(model, d, tb)
                rec["control"][t] = c_i
                rec["filter_step"][t] = sub == 0 or physics_rate
                obj = d.qpos[tb["obj_qadr"]:tb["obj_qadr"] + 3]
                rec["reach"][t] = np.linalg.norm(state.tips[0] - obj, axis=-1).max()
                if self.G:
                    terms = ftodg_terms(state, cfg.ftodg, self.x_d[s, i:i + 1],
                                        self.R_d[s, i:i + 1] if cfg.skill == "reorient" else None)
                    a, b = grasp_force_rows(state, terms, cfg.ftodg, cfg.skill)
                    rec["band_p"][t] = np.einsum("fg,fg->f", a[0], self.gains[s, sub, i]) + b[0]
                raw = self.ctrl[s, sub, i]
                over = np.abs(raw[tb["act"]]) > limits[tb["act"]] * (1 + 1e-9)
                over &= tb["mask"]
                rec["saturated"][t] = over.any(1)
                q = d.qpos[tb["qadr"]]
                near = ((q - lo < LIMIT_TOL) | (hi - q < LIMIT_TOL)) & tb["mask"]
                rec["at_limit"][t] = near.any(1)
                for fi in np.flatnonzero(rec["saturated"][t]):
                    sat_joint.setdefault(int(fi), names[fi][int(np.flatnonzero(over[fi])[0])])
                for fi in np.flatnonzero(rec["at_limit"][t]):
                    lim_joint.setdefault(int(fi), names[fi][int(np.flatnonzero(near[fi])[0])])
                d.ctrl[:] = np.clip(raw, -limits, limits)
                # the force each tip commands by the static model (14), from the torques actually applied
                f_cmd = static_tip_forces(state.J, (d.ctrl[tb["act"]] * tb["mask"])[None])[0]
                d_vf = state.tips[0].mean(0) if not self.G else terms.x_vf[0]
                d_vf = d_vf - state.tips[0]
                d_vf /= np.linalg.norm(d_vf, axis=-1, keepdims=True)
                mujoco.mj_step(model, d)
                self._read_contacts(model, d, tb, rec, t, f_cmd, d_vf)
                t += 1
        err = max(err, float(np.abs(d.qpos - self._qpos_of(model, self.end_state[i])).max()))
        mujoco.mj_kinematics(model, d)
        obj = d.qpos[tb["obj_qadr"]:tb["obj_qadr"] + 3]
        final_reach = float(np.linalg.norm(d.site_xpos[tb["sites"]] - obj, axis=-1).max())
        ev: dict[str, Any] = {
            "env": i, "object": str(task.env_object[i]), "fingers": list(self.fingers), "dt": float(model.opt.timestep),
            "substeps": self.S, "control_steps": len(steps), "window_truncated": len(steps) < self.W,
            "goal_age": self.goal_age[[c % self.W for c in steps], i].tolist(),
            "reset_age": self.reset_age[[c % self.W for c in steps], i].tolist(),
            "goal_switched": bool(self.goal_switched[i]),
            "steps_since_goal": int(self.since_goal[i]), "steps_since_reset": int(self.since_reset[i]),
            "goal_jump_mm": self._goal_jump(steps, i),
            "eps": self.eps[[c % self.W for c in steps], i].tolist(),
            "f_min": float(cfg.filter.f_min), "f_max": float(cfg.filter.f_max),
            "friction": float(model.geom_friction[tb["obj_geom"], 0]),
            "object_mass": float(model.body_mass[tb["obj_body"]]),
            "replay_error": err, "final_reach": final_reach, "obj_reach": float(task.obj_reach[i]),
            "reproduces_drop": bool(final_reach > task.obj_reach[i] and err < 1e-6),
            "saturated_joint": {self.fingers[k]: v for k, v in sat_joint.items()},
            "limit_joint": {self.fingers[k]: v for k, v in lim_joint.items()},
        }
        ev.update({k: v.tolist() for k, v in rec.items()})
        if self.counterfactual:
            from tsigl.experiments.counterfactual import goal_step_counterfactual

            ev["counterfactual"] = goal_step_counterfactual(self, i, model, tb, steps)
        ev["classification"] = classify(ev)
        return ev

    def _goal_jump(self, steps: list[int], i: int) -> float | None:
        """Size of the last goal step inside the window, mm (None if the goal did not change in it)."""
        jump = None
        for a, b in zip(steps[:-1], steps[1:]):
            if self.goal_age[b % self.W, i] == 1:
                dx = np.linalg.norm(self.x_d[b % self.W, i] - self.x_d[a % self.W, i])
                jump = float(dx * 1000.0)
        return jump

    def _qpos_of(self, model: mujoco.MjModel, state: np.ndarray) -> np.ndarray:
        # mjSTATE_INTEGRATION begins with time, then qpos
        return state[1:1 + model.nq]

    def _hand_state(self, model: mujoco.MjModel, d: mujoco.MjData, tb: dict[str, Any]) -> HandState:
        F, nj = tb["mask"].shape
        J = np.zeros((1, F, 3, nj))
        jacp = np.zeros((3, model.nv))
        for fi in range(F):
            mujoco.mj_jacSite(model, d, jacp, None, int(tb["sites"][fi]))
            J[0, fi][:, tb["mask"][fi]] = jacp[:, tb["dof"][fi][tb["mask"][fi]]]
        qd = (d.qvel[tb["dof"]] * tb["mask"])[None]
        qa = tb["obj_qadr"]
        obj_pos = d.qpos[qa:qa + 3][None].copy()
        return HandState.trusted(d.site_xpos[tb["sites"]][None].copy(), J, qd, tb["mask"], obj_pos,
                                 quat_to_mat(d.qpos[qa + 3:qa + 7][None].copy()))

    def _read_contacts(self, model, d, tb, rec, t, f_cmd, d_vf) -> None:
        """The real contact forces of the step just taken (d.contact belongs to its start state), and the
        commanded tip force ``f_cmd`` (F, 3) seen about each finger's real contact normal: its normal part,
        its tangential/(μ normal) ratio, and the angle of that normal from the model's direction ``d_vf``."""
        og, F = tb["obj_geom"], tb["mask"].shape[0]
        f6, v_obj, v_fin = np.zeros(6), np.zeros(6), np.zeros(6)
        pts = [[] for _ in range(F)]
        strongest = np.zeros(F)
        mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_BODY, tb["obj_body"], v_obj, 0)
        obj_com = d.xpos[tb["obj_body"]]
        w = v_obj[:3]
        rec["obj_speed"][t] = np.linalg.norm(v_obj[3:])
        for k in range(d.ncon):
            con = d.contact[k]
            if con.efc_address < 0 or og not in (con.geom1, con.geom2):
                continue
            other = con.geom2 if con.geom1 == og else con.geom1
            mujoco.mj_contactForce(model, d, k, f6)
            n = f6[0]
            rec["max_normal"][t] = max(rec["max_normal"][t], n)
            fi = tb["geom_finger"][other]
            if fi < 0:
                rec["other_normal"][t] += n
                continue
            tang = float(np.hypot(f6[1], f6[2]))
            mu = float(con.friction[0])
            rec["normal"][t, fi] += n
            rec["tangential"][t, fi] += tang
            rec["mu"][t, fi] = mu
            if n > 1e-9:
                rec["ratio"][t, fi] = max(rec["ratio"][t, fi], tang / (mu * n))
            # slip: the object's velocity at the contact point relative to the finger's, in the tangent plane
            p = con.pos
            mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_GEOM, int(other), v_fin, 0)
            gp = d.geom_xpos[other]
            rel = (v_obj[3:] + np.cross(w, p - obj_com)) - (v_fin[3:] + np.cross(v_fin[:3], p - gp))
            normal = con.frame[:3]
            rel_t = rel - normal * (rel @ normal)
            rec["slip_speed"][t, fi] = max(rec["slip_speed"][t, fi], float(np.linalg.norm(rel_t)))
            pts[fi].append(p.copy())
            if n > strongest[fi]:
                # frame[:3] points from geom1 to geom2: turn it to point from the finger into the object
                n_in = con.frame[:3] * (1.0 if con.geom2 == og else -1.0)
                fn = float(f_cmd[fi] @ n_in)
                ft = float(np.linalg.norm(f_cmd[fi] - fn * n_in))
                strongest[fi] = n
                rec["cmd_normal"][t, fi] = fn
                # a tip that commands no push into the object is outside every cone: a large finite value
                # keeps the evidence valid JSON
                rec["cmd_ratio"][t, fi] = min(ft / (mu * fn), CMD_RATIO_CAP) if fn > 1e-9 else CMD_RATIO_CAP
                rec["normal_angle"][t, fi] = float(np.degrees(np.arccos(np.clip(n_in @ d_vf[fi], -1, 1))))
        # pivoting: the object's rotation about the line through two fingers' contacts
        wn = float(np.linalg.norm(w))
        best, align = 0.0, 0.0
        centres = [np.mean(p, axis=0) if p else None for p in pts]
        for a in range(F):
            for b in range(a + 1, F):
                if centres[a] is None or centres[b] is None:
                    continue
                ax = centres[b] - centres[a]
                ln = np.linalg.norm(ax)
                if ln < 1e-6:
                    continue
                r = abs(float(w @ ax) / ln)
                if r > best:
                    best, align = r, r / wn if wn > 0 else 0.0
        rec["pivot_rate"][t], rec["pivot_align"][t] = best, align


def contact_record(T: int, F: int) -> dict[str, np.ndarray]:
    """Zeroed arrays for ``T`` physics steps of ``F`` fingers: what :meth:`DropRecorder._read_contacts` fills."""
    rec = {k: np.zeros((T, F)) for k in ("normal", "tangential", "ratio", "mu", "slip_speed", "cmd_normal",
                                         "cmd_ratio", "normal_angle")}
    rec.update({k: np.zeros(T) for k in ("pivot_rate", "pivot_align", "max_normal", "other_normal", "obj_speed")})
    return rec


# ---- classification ------------------------------------------------------------------------------------
def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def _lost_contact(normal: np.ndarray) -> tuple[int | None, int | None]:
    """(physics step, finger) of the first finger that was touching and then stayed below CONTACT_N for
    LOST_STEPS steps; (None, None) if every touching finger kept touching."""
    T, F = normal.shape
    best: tuple[int | None, int | None] = (None, None)
    for f in range(F):
        touching = normal[:, f] > CONTACT_N
        if not touching.any():
            continue
        start = _first(touching)
        run = 0
        for t in range(start, T):
            run = 0 if touching[t] else run + 1
            if run >= LOST_STEPS:
                onset = t - LOST_STEPS + 1
                if best[0] is None or onset < best[0]:
                    best = (onset, f)
                break
    return best


def classify(ev: dict[str, Any]) -> dict[str, Any]:
    """Causes of one drop from its evidence (the dict :meth:`DropRecorder.replay` builds; per-physics-step
    series of T rows, per-finger columns).

    Returns ``flags``: cause -> {"t": onset in s before the drop (> 0), "step": physics step of the onset,
    "finger": name or None, "standing": whether it held from the first step of a full window}, and
    ``primary``: the flag with the earliest onset that was not standing (conditions that already held while
    the grasp still held do not explain when it failed), ties broken by the order of :data:`CAUSES`; a
    standing flag only when there is nothing else; "unexplained" when no flag is raised.
    """
    fingers = list(ev["fingers"])
    normal = np.asarray(ev["normal"], float)
    T, F = normal.shape
    dt = float(ev["dt"])
    ctrl_of = np.asarray(ev["control"], int)
    touching = normal > CONTACT_N
    flags: dict[str, dict[str, Any]] = {}

    def flag(name: str, step: int | None, finger: int | None = None) -> None:
        if step is None:
            return
        flags[name] = {"step": int(step), "t": round((T - step) * dt, 6),
                       "finger": None if finger is None else fingers[int(finger)],
                       "standing": bool(step == 0 and not ev.get("window_truncated", False))}

    def per_finger(mask: np.ndarray) -> tuple[int | None, int | None]:
        steps = [(_first(mask[:, f]), f) for f in range(F)]
        steps = [(s, f) for s, f in steps if s is not None]
        return min(steps) if steps else (None, None)

    ratio = np.asarray(ev["ratio"], float)
    slip = touching & (ratio >= SLIP_RATIO) & (np.asarray(ev["slip_speed"], float) >= SLIP_SPEED)
    flag("slip", *per_finger(slip))
    # the force the torques command, seen about the measured normal, leaves the real friction cone: the
    # static model's direction d_i (tip to X_VF) is not the contact normal
    flag("cmd_outside_cone", *per_finger(touching & (np.asarray(ev["cmd_ratio"], float) > 1.0)))
    flag("torque_saturation", *per_finger(np.asarray(ev["saturated"], bool)))
    flag("joint_limit", *per_finger(np.asarray(ev["at_limit"], bool)))
    pivot = (np.asarray(ev["pivot_rate"], float) >= PIVOT_RATE) & (np.asarray(ev["pivot_align"], float) >= PIVOT_ALIGN)
    flag("pivot", _first(pivot))
    eps = np.asarray(ev["eps"], float)
    bad = np.flatnonzero(eps > EPS_TOL)
    if bad.size:
        flag("band_infeasible", _first(ctrl_of == bad[0]))
    p = np.asarray(ev["band_p"], float)
    if p.any():
        out = (p < ev["f_min"] - BAND_TOL) | (p > ev["f_max"] + BAND_TOL)
        filt = np.asarray(ev["filter_step"], bool)
        # the band must hold at the control step's filter call and fail later inside the same period
        held = np.zeros_like(out)
        for c in np.unique(ctrl_of):
            rows = np.flatnonzero(ctrl_of == c)
            at_call = rows[filt[rows]]
            if at_call.size and not out[at_call[0]].any():
                held[rows] = ~filt[rows, None]
        flag("band_exit", *per_finger(out & held))
    lost, lost_f = _lost_contact(normal)
    if lost is not None:
        age = np.asarray(ev["goal_age"], int)[ctrl_of[lost]]
        r_age = np.asarray(ev["reset_age"], int)[ctrl_of[lost]]
        if r_age == age and r_age <= TRANSIENT_STEPS:
            flag("contact_lost_after_reset", lost, lost_f)
        elif age <= TRANSIENT_STEPS:
            flag("contact_lost_after_goal", lost, lost_f)
    order = {c: k for k, c in enumerate(CAUSES)}
    events = sorted((v["step"], order[k], k) for k, v in flags.items() if not v["standing"])
    standing = sorted((v["step"], order[k], k) for k, v in flags.items() if v["standing"])
    primary = (events or standing or [(0, 0, "unexplained")])[0][2]
    res = {"primary": primary, "primary_finger": flags[primary]["finger"] if primary in flags else None,
           "flags": flags}
    res["contact_lost"] = None if lost is None else {"step": lost, "t": round((T - lost) * dt, 6),
                                                     "finger": fingers[lost_f]}
    return res


__all__ = ["CAUSES", "DEFAULT_WINDOW", "DropRecorder", "classify"]
