"""Initial grasps: states in which the chosen fingertips touch the object, held under gravity by FTODG.

How a grasp is produced (once per object, size variant and finger set; cached on disk):

1. The object is placed at the grasp centre (``GRASP_CENTRE`` plus the finger set's ``CENTRE_OFFSET``,
   a few mm of random offset and a random yaw). For each finger, a ray cast from outside towards the
   centre, along that finger's approach direction in the VF plane, finds the object's surface.
2. Damped-least-squares inverse kinematics puts each tip site ``PAD_OFFSET + CLEARANCE`` outside that
   surface point (the site sits on the distal capsule's axis, the pad is ~7 mm from it), starting from
   a pre-shape found by inverse kinematics for a 2 cm cylinder. The fingers start clear of the object.
3. With gravity off, FTODG's stable-grasp term closes the fingers onto the object for ``CLOSE_TIME``.
4. Gravity is switched on, the joint springs get their rest posture at the grasp, and the grasp
   settles for ``SETTLE_TIME``.
5. A candidate is kept if every chosen fingertip touches the object, no hand geom penetrates it by more
   than ``MAX_PENETRATION``, and the object moved less than ``MAX_SETTLE_MOTION``.
6. Robustness: each survivor runs for ``ROBUST_TIME`` under FTODG at the tasks' settings (f_d 400,
   C 0.05, springs 0.25) in ``ROBUST_DRAWS`` copies with randomized physics; after ``ROBUST_GOAL_AT``
   each copy gets a random goal at the fixed-gain baseline's mid-range gains (a VF offset with P for
   three fingers, a rotation with O_n, O_t for four). It is kept only if the object stays within reach
   in all of them. Marginal grasps (a finger near an edge, low friction) would otherwise show up as
   drops during training that no gain filter can prevent.

Nothing here depends on the object's kind: the ray cast finds whatever geom its shape
(:mod:`tsigl.shapes`) built, and the widths, the reach and the cache key ask the shape. An object from a
JSON file is grasped the same way, in the orientation its file gives; its cache key hashes what the object
is (sizes, vertices, mass, friction, name), not its path. Where no grasp survives,
the error says which sizes the hand does grasp.

Resets then draw one cached grasp at random (varied centre, yaw and, for primitives, size), which is
the randomization of "position and posture" around them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tsigl.control.ftodg import FTODGConfig, virtual_frame_position
from tsigl.hand import constants as C
from tsigl.hand.description import GraspLayout, HandDescription
from tsigl.hand.hands import DEFAULT_HAND, SHADOW, hand_description
from tsigl.hand.model import HandConfig
from tsigl.rotations import axis_angle_to_mat
from tsigl.objects import ALL_OBJECTS, ObjectSpec, build_scene, get_object, is_object_file, sample_object
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.tasks.config import GRASP_VERSION, GRASP_VERSIONS
from tsigl.tasks.controller import ControllerConfig, FTODGController

#: The Shadow Hand's grasp centre, world frame, m (its description's ``grasp_centre``).
GRASP_CENTRE = np.array(SHADOW.grasp_centre)
PAD_OFFSET = 0.0075
CLEARANCE = 0.003
CLOSE_TIME = 0.4
SETTLE_TIME = 0.8
MAX_PENETRATION = 0.001
MAX_SETTLE_MOTION = 0.012
ROBUST_TIME = 3.0
ROBUST_GOAL_AT = 1.0
ROBUST_DRAWS = 4
#: the excitation: goal ranges and the baseline's mid-range gains (K_max / 2). ROBUST_GOAL_POS is the skill-2
#: range the packaged grasps were made with; the task's default is now half of it (TaskConfig.goals.goal_pos_range),
#: so the excitation is harsher than the goals. Changing it changes every grasp file's hash key.
ROBUST_GOAL_POS = (0.008, 0.008, 0.004)
ROBUST_GOAL_ROT = 0.3
ROBUST_P = 1000.0
ROBUST_O = 5.0
#: FTODG and spring settings of the robustness hold: those of the tasks (TaskConfig defaults)
ROBUST_FTODG = {"f_d": 400.0, "damping": 0.05}
ROBUST_JOINT_STIFFNESS = 0.25
#: Orientation of each object in the grasp (w, x, y, z) before the random yaw: flat faces to the fingers.
#: The prism turns a flat face (not an edge) to the thumb; the spam can turns its thin side to it.
BASE_QUAT: dict[str, tuple[float, float, float, float]] = {
    "triangular_prism": (0.0, 0.0, 0.0, 1.0),
    "spam_can": (0.7071067811865476, 0.0, 0.0, 0.7071067811865476),
    "cuboid": (0.7071067811865476, 0.0, 0.0, 0.7071067811865476),
    # lying down, long axis along x: standing, its lower half would intersect the proximal phalanges
    "mustard_bottle": (0.7071067811865476, 0.0, -0.7071067811865476, 0.0),
}
#: The Shadow Hand's grasp layouts by version (its description's ``grasp_layouts``; the data, with why each
#: value is what it is, in :mod:`tsigl.hand.constants`), and the names of its version 1 tables.
LAYOUTS: dict[int, GraspLayout] = SHADOW.grasp_layouts
SEED_POSTURE: dict[str, tuple[float, ...]] = dict(SHADOW.seed_posture)
CENTRE_OFFSET, FINGER_ANGLES, OBJECT_FINGER_ANGLES = C.CENTRE_OFFSET, C.FINGER_ANGLES, C.OBJECT_FINGER_ANGLES
#: The finger sets a grasp layout exists for (every version has the same).
FINGER_SETS: tuple[tuple[str, ...], ...] = tuple(C.FINGER_ANGLES)
assert tuple(LAYOUTS) == GRASP_VERSIONS, "a grasp version without a layout, or a layout without a version"


@dataclass(frozen=True)
class GraspConfig:
    """How initial grasps are generated and how strongly they are held."""

    fingers: tuple[str, ...] = ("th", "ff", "mf")
    """The finger set; one of the keys of :data:`FINGER_ANGLES`."""
    count: int = 8
    """Grasps kept per object."""
    seed: int = 0
    """Seed of the centre offsets, yaws and primitive sizes."""
    centre_jitter: float = 0.003
    """Uniform jitter of the grasp centre per axis in the VF plane, m."""
    yaw_jitter: float = 0.25
    """Uniform jitter of the object's yaw about the palm normal, rad."""
    f_d: float = 200.0
    """Stable-grasp stiffness used while closing and settling, N/m."""
    joint_stiffness: float = 0.05
    """Passive joint springs during settling, N·m/rad (see :attr:`SimConfig.joint_stiffness`)."""
    version: int = GRASP_VERSION
    """The grasp layout (:data:`LAYOUTS`): where the object sits and from where the fingers approach it."""
    hand: str = DEFAULT_HAND
    """The hand (:func:`tsigl.hand.hands.hand_description`: a shipped hand's name or a description file)."""

    def __post_init__(self) -> None:
        desc = hand_description(self.hand)
        fingers = desc.check_fingers(self.fingers)
        layouts = desc.grasp_layouts
        if not layouts:
            raise ValueError(f"hand {desc.name!r} has no grasp layouts, so it cannot make grasps; its description "
                             "needs grasp_layouts and seed_posture")
        if isinstance(self.version, bool) or self.version not in layouts:
            raise ValueError(f"unknown grasp version {self.version!r} of hand {desc.name!r}; valid: "
                             f"{', '.join(map(str, layouts))}")
        if fingers not in layouts[self.version].finger_angles:
            raise ValueError(f"no grasp layout for fingers {fingers}; valid: {list(layouts[self.version].finger_angles)}")
        if self.count < 1:
            raise ValueError(f"count must be >= 1, got {self.count}")
        if self.f_d <= 0 or self.joint_stiffness < 0 or self.centre_jitter < 0 or self.yaw_jitter < 0:
            raise ValueError("f_d must be > 0; joint_stiffness, centre_jitter and yaw_jitter >= 0")


@dataclass
class GraspSet:
    """Cached grasps of one object: settled states ``qpos`` (K, nq), spring rest postures and objects.

    ``spring_ref`` (K, 22) is the hand posture at the end of the zero-gravity closing: with the joint
    springs resting there, the small sag under gravity to ``qpos`` is what carries the object's weight.
    """

    object_name: str
    fingers: tuple[str, ...]
    qpos: np.ndarray
    objects: list[ObjectSpec]
    spring_ref: np.ndarray
    hand: str = DEFAULT_HAND
    """The hand the grasps hold the object in (a name or description file)."""

    def __len__(self) -> int:
        return len(self.qpos)

    def hand_q(self, sim: BatchSim | None = None) -> np.ndarray:
        """Rest posture (K, 22) of the passive joint springs for each grasp (pass to set_spring_reference)."""
        return self.spring_ref

    def models(self, hand: HandConfig = HandConfig()) -> list[mujoco.MjModel]:
        """One compiled scene per grasp (its own object variant)."""
        cache: dict[tuple, mujoco.MjModel] = {}
        out = []
        for obj in self.objects:
            key = (obj.name, obj.size, obj.mass)
            if key not in cache:
                cache[key] = build_scene(obj, hand, description=self.hand)
            out.append(cache[key])
        return out


def _rotz(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def surface_distance(model: mujoco.MjModel, data: mujoco.MjData, centre: np.ndarray, u: np.ndarray) -> float:
    """Distance from ``centre`` to the object's surface along the unit direction ``u`` (ray cast)."""
    start = centre + 0.1 * u
    geomid = np.zeros(1, dtype=np.int32)
    group = np.zeros(6, dtype=np.uint8)
    group[0] = 1  # the object's geom group; hand geoms are in groups 1 and 4, the goal marker in 2
    dist = mujoco.mj_ray(model, data, start, -u, group, 1, -1, geomid)
    if dist < 0 or geomid[0] != model.geom(C.OBJECT_GEOM).id:  # the object's names belong to no hand
        raise RuntimeError("ray cast missed the object while placing fingertips")
    return 0.1 - dist


def solve_ik(model: mujoco.MjModel, data: mujoco.MjData, targets: dict[str, np.ndarray],
             seed: dict[str, tuple[float, ...]], iters: int = 200, damping: float = 1e-3,
             mid_range: float = 0.0, hand: HandDescription = SHADOW) -> float:
    """Damped least squares on each finger's joints to put its tip site at ``targets[finger]``.

    ``mid_range`` > 0 also moves the finger, in the null space of its tip's Jacobian (the joints a 3-D
    target leaves free: one for a finger, two for the thumb), towards the middle of each joint's range by
    that fraction of the way per iteration, so that the posture keeps margins from its limits.
    Writes the solution into ``data.qpos`` and returns the largest remaining tip error (m).
    """
    jac = np.zeros((3, model.nv))
    worst = 0.0
    for f, target in targets.items():
        joints = [model.joint(hand.joint_name(j)) for j in hand.finger_joints[f]]
        qadr = np.array([j.qposadr[0] for j in joints])
        vadr = np.array([j.dofadr[0] for j in joints])
        lo, hi = np.array([j.range[0] for j in joints]), np.array([j.range[1] for j in joints])
        data.qpos[qadr] = seed[f]
        site = model.site(hand.tip_sites[f]).id
        for it in range(iters):
            mujoco.mj_kinematics(model, data)
            err = target - data.site_xpos[site]
            # the pull stops for the last quarter: the damped projector leaks, so those iterations close the gap
            pulling = mid_range > 0 and it < 3 * iters // 4
            if np.linalg.norm(err) < 1e-5 and not pulling:
                break
            mujoco.mj_jacSite(model, data, jac, None, site)
            Jf = jac[:, vadr]
            pinv = Jf.T @ np.linalg.inv(Jf @ Jf.T + damping * np.eye(3))
            dq = pinv @ err
            if pulling:  # in units of each range, so that a small one (THJ2, ±0.21 rad) counts as much
                half = (hi - lo) / 2
                pull = mid_range * ((lo + hi) / 2 - data.qpos[qadr]) * half.mean() / half
                dq += (np.eye(len(qadr)) - pinv @ Jf) @ pull
            data.qpos[qadr] = np.clip(data.qpos[qadr] + np.clip(dq, -0.2, 0.2), lo, hi)
        mujoco.mj_kinematics(model, data)
        worst = max(worst, float(np.linalg.norm(target - data.site_xpos[site])))
    return worst


def _candidate(obj: ObjectSpec, cfg: GraspConfig, hand: HandConfig, rng: np.random.Generator):
    """Place one object variant and pre-shape the fingers around it; returns (model, qpos0)."""
    desc, layout = hand_description(cfg.hand), _layout(cfg)
    centre = layout.centre(cfg.fingers)
    centre[:2] += rng.uniform(-cfg.centre_jitter, cfg.centre_jitter, 2)
    yaw = rng.uniform(-cfg.yaw_jitter, cfg.yaw_jitter) + np.radians(layout.object_yaw)
    quat = _quat_mul(_rotz(yaw), BASE_QUAT.get(obj.name, (1, 0, 0, 0)))
    model = build_scene(obj, hand, pos=centre, quat=quat, description=desc)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    targets = {}
    angles = layout.angles(obj.name, cfg.fingers)
    dirs = {f: np.array([np.cos(np.radians(a)), np.sin(np.radians(a)), 0.0]) for f, a in angles.items()}
    surface = {f: surface_distance(model, data, centre, u) for f, u in dirs.items()}
    clearance = {f: CLEARANCE for f in cfg.fingers}
    idle = ControllerConfig(idle_posture=layout.idle_posture)
    for f in desc.fingers:
        if f not in cfg.fingers:
            for j, q in zip(desc.finger_joints[f], idle.idle_q(f, desc)):
                data.qpos[model.joint(desc.joint_name(j)).qposadr[0]] = q
    seed = {f: desc.seed_posture[f] for f in cfg.fingers}
    # A finger that reaches its target with a curled posture can wrap into the object; back that finger
    # off in 3 mm steps until nothing of the hand penetrates the object.
    for _ in range(6):
        targets = {f: centre + dirs[f] * (surface[f] + PAD_OFFSET + clearance[f]) for f in cfg.fingers}
        solve_ik(model, data, targets, seed, mid_range=layout.mid_range, hand=desc)
        mujoco.mj_forward(model, data)
        bad = _penetrating_fingers(model, data, desc)
        if not bad:
            return model, data.qpos.copy()
        for f in bad & set(cfg.fingers):
            clearance[f] += 0.003
        if not bad & set(cfg.fingers):
            break
    return model, None


def _layout(cfg: GraspConfig) -> GraspLayout:
    """The pre-shape ``cfg`` makes grasps with: its hand's layout of its version."""
    return hand_description(cfg.hand).grasp_layouts[cfg.version]


def _penetrating_fingers(model: mujoco.MjModel, data: mujoco.MjData, hand: HandDescription = SHADOW) -> set[str]:
    """Fingers with any geom inside the object (contact distance < 0); "palm" for a geom of no finger."""
    obj = model.geom(C.OBJECT_GEOM).id
    finger_of = _finger_of_body(model, hand)
    out = set()
    for c in data.contact[: data.ncon]:
        if obj in (c.geom1, c.geom2) and c.dist < 0:
            body = int(model.geom_bodyid[c.geom2 if c.geom1 == obj else c.geom1])
            out.add(finger_of.get(body, "palm"))
    return out


def _finger_of_body(model: mujoco.MjModel, hand: HandDescription) -> dict[int, str]:
    """Body id -> the finger whose base body's subtree holds it."""
    base = {model.body(bs[0]).id: f for f, bs in hand.finger_bodies.items()}
    out = {}
    for b in range(model.nbody):
        a = b
        while a > 0 and a not in base:
            a = int(model.body_parentid[a])
        if a in base:
            out[b] = base[a]
    return out




def contact_report(sim: BatchSim, i: int, fingers: tuple[str, ...]) -> tuple[set[str], float]:
    """Fingers whose distal geom touches the object in env ``i``, and the deepest hand-object penetration (m)."""
    m, d = sim.models[i], sim.data(i)
    obj = sim.obj_geom
    distal = {m.geom(sim.hand.pad_geoms[f]).id: f for f in fingers}
    touching, deepest = set(), 0.0
    for c in d.contact[: d.ncon]:
        if obj not in (c.geom1, c.geom2):
            continue
        other = c.geom2 if c.geom1 == obj else c.geom1
        deepest = max(deepest, -float(c.dist))
        if other in distal and c.dist < 0.0005:
            touching.add(distal[other])
    return touching, deepest


def hold_test(sim: BatchSim, controller: FTODGController, seconds: float) -> np.ndarray:
    """Run FTODG for ``seconds`` and return each env's object displacement from its start (N,) in m."""
    start = sim.readout(controller.fingers).obj_pos
    sim.control_fn = controller
    sim.step(max(1, int(round(seconds / sim.dt))))
    sim.control_fn = None
    return np.linalg.norm(sim.readout(controller.fingers).obj_pos - start, axis=1)


def make_grasps(object_name: str, cfg: GraspConfig = GraspConfig(), hand: HandConfig = HandConfig()) -> GraspSet:
    """Generate ``cfg.count`` verified grasps of ``object_name`` (see the module docstring)."""
    get_object(object_name)  # validates the name
    rng = np.random.default_rng(cfg.seed)
    n_try = 3 * cfg.count
    objects = [get_object(object_name)] + [sample_object(object_name, rng) for _ in range(n_try - 1)]
    built, objs = [], []
    for o in objects:
        model, q0 = _candidate(o, cfg, hand, rng)
        if q0 is not None:
            built.append((model, q0))
            objs.append(o)
    if not built:
        _no_grasp(object_name, cfg, "no collision-free pre-shape found")
    objects, n_try = objs, len(built)
    models = [b[0] for b in built]
    # close in zero gravity: the env models are copies, so gravity can be switched per env
    sim = BatchSim(models, SimConfig(n_envs=n_try, seed=cfg.seed, joint_stiffness=0.0,
                                     randomization=RandomizationConfig(enabled=False)), hand=cfg.hand)
    sim.set_state(np.arange(n_try), np.stack([b[1] for b in built]))
    for m in sim.models:
        m.opt.gravity[:] = 0.0
    ctrl = FTODGController(sim, ControllerConfig(ftodg=FTODGConfig(fingers=cfg.fingers, f_d=cfg.f_d),
                                                 idle_posture=_layout(cfg).idle_posture))
    hold_test(sim, ctrl, CLOSE_TIME)
    closed = sim.qpos.copy()
    for m in sim.models:
        m.opt.gravity[:] = hand.gravity
        m.jnt_stiffness[sim._jnt_ids] = cfg.joint_stiffness
    sim.set_spring_reference(np.arange(n_try), closed[:, sim.hand_qpos_adr])
    moved = hold_test(sim, ctrl, SETTLE_TIME)
    sim.control_fn = None
    keep = []
    reasons = []
    for i in range(n_try):
        touching, deepest = contact_report(sim, i, cfg.fingers)
        if touching == set(cfg.fingers) and deepest <= MAX_PENETRATION and moved[i] <= MAX_SETTLE_MOTION:
            keep.append(i)
        else:
            reasons.append(f"touching={sorted(touching)} penetration={deepest * 1e3:.2f}mm moved={moved[i] * 1e3:.1f}mm")
    if os.environ.get("TSIGL_DEBUG_GRASPS"):
        print(object_name, cfg.fingers, "rejected:", *reasons, sep="\n  ")
    settled = sim.qpos.copy()
    sim.close()
    if keep:
        robust = _robust(models, settled, closed[:, sim.hand_qpos_adr], keep, objects, cfg)
        if os.environ.get("TSIGL_DEBUG_GRASPS"):
            print(object_name, cfg.fingers, "not robust:", sorted(set(keep) - set(robust)))
        keep = robust
    if not keep:
        _no_grasp(object_name, cfg, "no stable grasp found")
    keep = keep[: cfg.count]
    # the settled state is the one whose contacts were just verified
    return GraspSet(object_name, cfg.fingers, settled[keep], [objects[i] for i in keep],
                    closed[keep][:, sim.hand_qpos_adr], hand=cfg.hand)


def _no_grasp(object_name: str, cfg: GraspConfig, what: str) -> None:
    """Raise: a catalog object without grasps is a bug (RuntimeError), a user's object a user error
    (ValueError, one line in the CLI) that says which sizes the hand does grasp."""
    if not is_object_file(object_name):
        raise RuntimeError(f"{what} for {object_name} with fingers {cfg.fingers}")
    lo, hi = catalog_grasp_widths()
    axes = ((1, "between thumb and fingers (y)"), (0, "across the fingers (x)"), (2, "along the palm normal (z)"))
    sizes = ", ".join(f"{lo[i] * 1e3:.0f}-{hi[i] * 1e3:.0f} mm {axis}" for i, axis in axes)
    raise ValueError(f"object {get_object(object_name).name!r} ({object_name}): the hand cannot grasp it: {what} "
                     f"with fingers {', '.join(cfg.fingers)}; the catalog's objects, which it grasps, are {sizes} "
                     f"(e.g. a box of size [0.017, 0.014, 0.012], half extents in m)")


def catalog_grasp_widths() -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest full width (m) along x, y, z of the catalog's nominal objects as they are
    grasped (turned by :data:`BASE_QUAT`): a size range the hand is known to grasp."""
    widths = []
    for name in ALL_OBJECTS:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(BASE_QUAT.get(name, (1, 0, 0, 0)), float))
        widths.append(get_object(name).shape.widths(rot.reshape(3, 3)))
    return np.min(widths, axis=0), np.max(widths, axis=0)


def _set_excitation(ctrl: FTODGController, rng: np.random.Generator, reorient: bool) -> None:
    """Random goals around the current grasp at mid-range gains, as the fixed-gain baseline would run."""
    state = ctrl.hand_state()
    n, F = state.tips.shape[:2]
    if reorient:
        axis = rng.normal(size=(n, 3))
        angle = rng.uniform(0.0, ROBUST_GOAL_ROT, n)
        ctrl.R_d = axis_angle_to_mat(axis, angle) @ state.obj_rot
        ctrl.O_n = ctrl.O_t = np.full((n, F, 3), ROBUST_O)
    else:
        x_vf = virtual_frame_position(state.tips, ctrl.config.ftodg.f_d_array)
        ctrl.x_d = x_vf + rng.uniform(-1, 1, (n, 3)) * np.array(ROBUST_GOAL_POS)
        ctrl.P = np.full((n, F, 3), ROBUST_P)


def _robust(models: list[mujoco.MjModel], qpos: np.ndarray, spring_ref: np.ndarray, keep: list[int],
            objects: list[ObjectSpec], cfg: GraspConfig) -> list[int]:
    """The candidates of ``keep`` that hold their object for ROBUST_TIME in every randomized draw."""
    rows = [i for i in keep for _ in range(ROBUST_DRAWS)]
    sim = BatchSim([models[i] for i in rows], SimConfig(n_envs=len(rows), seed=cfg.seed + 1,
                                                        joint_stiffness=ROBUST_JOINT_STIFFNESS), hand=cfg.hand)
    idx = np.arange(len(rows))
    sim.set_state(idx, qpos[rows])
    sim.set_spring_reference(idx, spring_ref[rows])
    four = len(cfg.fingers) >= 4
    ctrl = FTODGController(sim, ControllerConfig(ftodg=FTODGConfig(fingers=cfg.fingers, sense_object_orientation=four,
                                                                   **ROBUST_FTODG),
                                                 idle_posture=_layout(cfg).idle_posture))
    sim.control_fn = ctrl
    half = np.array([objects[i].half_extents.max() for i in rows])
    held = np.ones(len(rows), dtype=bool)
    rng = np.random.default_rng(cfg.seed + 2)
    chunk = max(1, int(round(0.1 / sim.dt)))
    for k in range(int(round(ROBUST_TIME / 0.1))):
        if k == int(round(ROBUST_GOAL_AT / 0.1)):
            _set_excitation(ctrl, rng, four)
        sim.step(chunk)
        r = sim.readout(cfg.fingers)
        held &= in_reach(r.tips, r.obj_pos, half)
    sim.close()
    ok = held.reshape(len(keep), ROBUST_DRAWS).all(axis=1)
    return [i for i, good in zip(keep, ok) if good]


# ---- cache --------------------------------------------------------------------------------------------
def cache_dir() -> Path:
    """Where grasps are cached: ``$TSIGL_CACHE`` or ``~/.cache/tsigl``."""
    return Path(os.environ.get("TSIGL_CACHE", Path.home() / ".cache" / "tsigl")) / "grasps"


#: Grasps shipped with the package for the default configs (generating all of them takes minutes).
#: A file is used only if its name, which hashes everything the states depend on, matches; otherwise
#: the grasps are generated into :func:`cache_dir`. ``python -m tsigl.tasks.grasps`` refreshes them.
PACKAGED_DIR = Path(__file__).resolve().parent.parent / "data" / "grasps"


def _key(object_name: str, cfg: GraspConfig, hand: HandConfig) -> str:
    obj = get_object(object_name)
    from tsigl.objects import CONTACT_SOLIMP, CONTACT_SOLREF

    # everything the generated states depend on; a change to any of them regenerates the cache
    ident: object = object_name
    if is_object_file(object_name):
        # what the object is, not where its file lies: a moved file keeps its grasps, an edited one (any
        # size, mass, friction, vertex or name) gets new ones; the shape names what its sizes leave out
        ident = ["file", obj.name, obj.shape.geometry_digest()]
    settings = dataclasses.asdict(cfg)
    # version 1 hashes as before versions existed (its centre offset only where it is not zero), so that its
    # files keep their names; a later version hashes its whole layout
    version = settings.pop("version")
    # the Shadow Hand's grasps hash as before hands were described, so that their files keep their names
    desc = hand_description(settings.pop("hand"))
    hand_name = desc.name
    if version == 1:
        offset = _layout(cfg).centre_offset[cfg.fingers]
        layout = [offset] if any(offset) else []
    else:
        layout = [{"version": version, "layout": _layout(cfg).digest(cfg.fingers)}]
    if hand_name != SHADOW.name:
        # a hand from files: what it was made from, and the physics it sets over HandConfig's
        layout.append({"hand": hand_name, "source": desc.source_digest, "physics": dict(desc.physics)})
    blob = json.dumps([ident, obj.kind, obj.size, obj.mass, obj.friction, CONTACT_SOLREF, CONTACT_SOLIMP,
                       settings, dataclasses.asdict(hand), ROBUST_TIME,
                       ROBUST_DRAWS, ROBUST_FTODG, ROBUST_JOINT_STIFFNESS, ROBUST_GOAL_AT, ROBUST_GOAL_POS,
                       ROBUST_GOAL_ROT, ROBUST_P, ROBUST_O, 8] + layout,
                      sort_keys=True, default=str)
    hand_part = "" if hand_name == SHADOW.name else f"{hand_name}-"
    return f"{hand_part}{obj.name}-{'-'.join(cfg.fingers)}-{hashlib.sha1(blob.encode()).hexdigest()[:10]}.npz"


def grasp_file(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"), version: int = GRASP_VERSION,
               description: str = DEFAULT_HAND) -> str:
    """The file name of the default grasps of ``object_name`` for ``fingers`` in grasp layout ``version``;
    it hashes everything the grasp states depend on, so two runs with the same names started from the same
    grasps."""
    return _key(object_name, GraspConfig(fingers=tuple(fingers), version=version, hand=description), HandConfig())


def grasps_cached(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"), version: int = GRASP_VERSION,
                  description: str = DEFAULT_HAND) -> bool:
    """Whether the default grasps of ``object_name`` for ``fingers`` are on disk (cache or package), i.e.
    whether :func:`load_or_make_grasps` reads them instead of generating them (seconds to minutes)."""
    key = grasp_file(object_name, fingers, version, description)
    return (cache_dir() / key).exists() or (PACKAGED_DIR / key).exists()


def load_or_make_grasps(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
                        cfg: GraspConfig | None = None, hand: HandConfig = HandConfig(),
                        version: int = GRASP_VERSION, description: str = DEFAULT_HAND) -> GraspSet:
    """Cached grasps of ``object_name`` for ``fingers`` of the hand ``description`` in grasp layout ``version``
    (``cfg``, where given, sets all three), generating and saving them on first use."""
    cfg = cfg or GraspConfig(fingers=tuple(fingers), version=version, hand=description)
    key = _key(object_name, cfg, hand)
    path = cache_dir() / key
    if not path.exists() and (PACKAGED_DIR / key).exists():
        path = PACKAGED_DIR / key
    if path.exists():
        z = np.load(path, allow_pickle=False)
        specs = json.loads(str(z["objects"]))
        objects = []
        for s in specs:
            base = get_object(object_name)
            verts = None if base.vertices is None else np.asarray(s.pop("vertices"))
            s.pop("vertices", None)
            objects.append(ObjectSpec(**{**s, "size": tuple(s["size"])}, vertices=verts))
        return GraspSet(object_name, cfg.fingers, z["qpos"], objects, z["spring_ref"], hand=cfg.hand)
    grasps = make_grasps(object_name, cfg, hand)
    path.parent.mkdir(parents=True, exist_ok=True)
    specs = []
    for o in grasps.objects:
        d = {k: v for k, v in dataclasses.asdict(o).items() if k != "vertices"}
        d["vertices"] = None if o.vertices is None else o.vertices.tolist()
        specs.append(d)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")  # runs side by side may build the same grasps
    np.savez(tmp, qpos=grasps.qpos, spring_ref=grasps.spring_ref, objects=json.dumps(specs))
    os.replace(tmp, path)
    return grasps


#: How far beyond the object's largest half extent a fingertip may be before the object counts as
#: out of that finger's reach (a drop), m.
REACH_MARGIN = 0.02


def in_reach(tips: np.ndarray, obj_pos: np.ndarray, half_extent: np.ndarray | float,
             margin: float = REACH_MARGIN) -> np.ndarray:
    """(N,) True where the object centre is within ``half_extent + margin`` of every fingertip.

    tips (N, F, 3), obj_pos (N, 3), half_extent scalar or (N,) (the object's largest half extent).
    """
    dist = np.linalg.norm(tips - obj_pos[:, None, :], axis=-1)
    return (dist <= np.asarray(half_extent)[..., None] + margin).all(axis=1)


def finger_sets(version: int = GRASP_VERSION, hand: str = DEFAULT_HAND) -> tuple[tuple[str, ...], ...]:
    """The finger sets ``hand``'s grasp layout ``version`` makes grasps of."""
    return tuple(hand_description(hand).grasp_layouts[version].finger_angles)


def _refresh_packaged(version: int = GRASP_VERSION, hand: str = DEFAULT_HAND) -> None:
    """Generate the packaged grasps of every catalog object and every finger set of ``hand``'s layout
    ``version`` (default configs). The files of other versions stay: runs made with them resume and evaluate."""
    from tsigl.objects import resolve_objects

    PACKAGED_DIR.mkdir(parents=True, exist_ok=True)
    for fingers in finger_sets(version, hand):
        for name in resolve_objects("all"):
            key = _key(name, GraspConfig(fingers=fingers, version=version, hand=hand), HandConfig())
            if not (cache_dir() / key).exists():
                load_or_make_grasps(name, fingers, version=version, description=hand)
            (PACKAGED_DIR / key).write_bytes((cache_dir() / key).read_bytes())
            print(key)


if __name__ == "__main__":
    import sys

    # python -m tsigl.tasks.grasps [VERSION [HAND]]
    _refresh_packaged(*(int(v) for v in sys.argv[1:2]), *sys.argv[2:3])
