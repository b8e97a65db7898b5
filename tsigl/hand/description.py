"""A hand description: everything tsigl needs to know about one robot hand, in one object.

FTODG, the filter, the grasps, the tasks, the renderer and the gym envs read a hand through a
:class:`HandDescription` instead of naming the Shadow Hand's parts: its fingers (thumb first), each
finger's joints (proximal to distal), tip sites and contact pads, the bodies of each finger, the torque
motors and their limits, the palm frame (where the palm faces, hence where gravity points), the point
the grasps are centred on, the posture of a finger outside the grasp, and the function that builds its
MuJoCo model. The Shadow Hand is one description (:data:`tsigl.hand.hands.SHADOW`);
:func:`tsigl.hand.hands.hand_description` looks one up by name or reads a user's description file.

Names in the model are ``prefix + name`` for joints, and ``actuator_prefix + joint`` for the torque
motors tsigl adds; the description's own tables use the short names.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import mujoco

    from tsigl.hand.model import HandConfig


def _frozen(d: Mapping) -> Mapping:
    return MappingProxyType({k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class HandDescription:
    """One hand (see the module docstring). Checked on creation: every finger has joints, a tip site, a
    pad and bodies; every joint has a positive torque limit; the palm normal is a unit vector."""

    name: str
    fingers: tuple[str, ...]
    """Finger names, thumb first (FTODG's virtual frame and the grasps assume a thumb opposing the rest)."""
    finger_joints: Mapping[str, tuple[str, ...]]
    """Each finger's joints, proximal to distal, short names (the model's are ``prefix + name``)."""
    tip_sites: Mapping[str, str]
    """Each finger's fingertip site in the model (the paper's X_i)."""
    pad_geoms: Mapping[str, str]
    """Each finger's distal collision geom, the one meant to touch the object."""
    finger_bodies: Mapping[str, tuple[str, ...]]
    """Each finger's bodies in the model, its base first (its subtree is the finger, for contact sensing)."""
    torque_limits: Mapping[str, float]
    """Each joint's motor limit, N·m."""
    build: Callable[[HandConfig, HandDescription], mujoco.MjSpec] = field(repr=False)
    """``build(hand_config, description)`` -> the hand's :class:`mujoco.MjSpec`, with one torque motor per joint
    (named :meth:`actuator_name`) and no object; :func:`tsigl.hand.hands.build_hand_spec` calls it."""
    prefix: str = ""
    """Prefix of the joint names in the model."""
    actuator_prefix: str = "tsigl:M_"
    """Prefix of the motor names tsigl adds, before the short joint name."""
    palm_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Direction the palm faces (palm -> grasped object), world frame. The tasks simulate gravity "away from
    the palm" as :attr:`tsigl.hand.model.HandConfig.gravity` gives it, +z; a hand whose palm faces elsewhere
    sets its gravity in :attr:`physics`."""
    grasp_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The point the grasps are centred on, world frame, m (a grasp layout offsets it per finger set)."""
    idle_posture: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    """Each finger's joint angles while it is outside the grasp (rad), held by a joint PD."""
    grasp_layouts: Mapping[int, GraspLayout] = field(default_factory=dict)
    """The grasp pre-shapes by grasp version (:class:`GraspLayout`); a hand without any cannot make grasps."""
    seed_posture: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    """Each finger's joint angles from which the grasps' inverse kinematics starts (rad)."""
    physics: Mapping[str, object] = field(default_factory=dict)
    """Physics settings this hand needs other than :class:`tsigl.hand.model.HandConfig`'s defaults (field ->
    value), applied whenever it is built: e.g. the LEAP hand's box pads are unstable at the impratio of 100
    that the Shadow Hand's capsule tips need."""
    task_settings: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    """Per skill ("grasp", "reposition", "reorient"), the task settings (:class:`tsigl.tasks.config.TaskConfig`
    fields) this hand sets over the task presets', before the user's own: the presets' forces and gains
    are the Shadow Hand's, and a hand with weaker motors needs its own (:func:`tsigl.tasks.config.with_hand`)."""
    method_settings: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    """Per method, the task settings this hand sets for that method alone, after :attr:`task_settings`: the
    LEAP hand turns on ``tsigl-safe``'s torque rows, which its weak motors need and other methods lack."""
    source_digest: str = ""
    """A hash of the files a hand read from files was made from (its model, and its description less its
    ``task_settings``), so that its cached grasps are made again when either changes; empty for a hand
    built in code."""

    def __post_init__(self) -> None:
        where = f"hand {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a hand description needs a name, got {self.name!r}")
        object.__setattr__(self, "fingers", tuple(self.fingers))
        for attr in ("finger_joints", "tip_sites", "pad_geoms", "finger_bodies", "torque_limits", "idle_posture",
                     "seed_posture", "physics"):
            object.__setattr__(self, attr, _frozen(getattr(self, attr)))
        for attr, what in (("task_settings", "a skill"), ("method_settings", "a method")):
            value = getattr(self, attr)
            if not isinstance(value, Mapping) or not all(isinstance(v, Mapping) for v in value.values()):
                raise ValueError(f"{where}: {attr} must map {what} to its settings")
            object.__setattr__(self, attr, _frozen({k: _frozen(v) for k, v in value.items()}))
        if len(self.fingers) < 3 or len(set(self.fingers)) != len(self.fingers):
            raise ValueError(f"{where}: needs at least 3 distinct fingers, got {self.fingers}")
        for attr in ("finger_joints", "tip_sites", "pad_geoms", "finger_bodies"):
            missing = [f for f in self.fingers if not getattr(self, attr).get(f)]
            if missing:
                raise ValueError(f"{where}: {attr} names nothing for finger(s) {', '.join(missing)}")
            extra = sorted(set(getattr(self, attr)) - set(self.fingers))
            if extra:
                raise ValueError(f"{where}: {attr} names unknown finger(s) {', '.join(extra)}")
        joints = self.joints
        if len(set(joints)) != len(joints):
            raise ValueError(f"{where}: a joint belongs to two fingers")
        bad = [j for j in joints if not (isinstance(self.torque_limits.get(j), (int, float))
                                          and math.isfinite(self.torque_limits[j]) and self.torque_limits[j] > 0)]
        if bad:
            raise ValueError(f"{where}: torque_limits needs a positive limit for joint(s) {', '.join(bad)}")
        n = math.sqrt(sum(x * x for x in self.palm_normal))
        if len(self.palm_normal) != 3 or not math.isfinite(n) or abs(n - 1) > 1e-6:
            raise ValueError(f"{where}: palm_normal must be a unit 3-vector, got {self.palm_normal}")
        if len(self.grasp_centre) != 3 or not all(math.isfinite(x) for x in self.grasp_centre):
            raise ValueError(f"{where}: grasp_centre must be 3 finite numbers, got {self.grasp_centre}")
        for what, postures in (("seed", self.seed_posture), ("idle", self.idle_posture)):
            for f, q in postures.items():
                if f not in self.finger_joints or len(q) != len(self.finger_joints[f]):
                    raise ValueError(f"{where}: {what} posture of {f!r} must be one angle per joint of that finger")
        for v, layout in self.grasp_layouts.items():
            bad = [f for fs in layout.finger_angles for f in fs if f not in self.fingers or f not in self.seed_posture]
            if not isinstance(layout, GraspLayout) or bad:
                raise ValueError(f"{where}: grasp layout {v} must be a GraspLayout whose fingers have seed postures"
                                 + (f" (not {', '.join(sorted(set(bad)))})" if bad else ""))
        if not callable(self.build):
            raise ValueError(f"{where}: build must be callable (HandConfig, HandDescription -> mujoco.MjSpec)")

    @property
    def joints(self) -> tuple[str, ...]:
        """Every hand joint, in finger order; one motor per entry."""
        return tuple(j for f in self.fingers for j in self.finger_joints[f])

    @property
    def max_finger_joints(self) -> int:
        """The most joints of any finger: per-finger arrays are zero-padded to this width."""
        return max(len(v) for v in self.finger_joints.values())

    def joint_name(self, joint: str) -> str:
        """The model's name of ``joint``."""
        return self.prefix + joint

    def actuator_name(self, joint: str) -> str:
        """Name of the tsigl motor that drives ``joint`` (a short name)."""
        return self.actuator_prefix + joint

    def check_fingers(self, fingers) -> tuple[str, ...]:
        """``fingers`` as a tuple, raising a one-line ``ValueError`` on unknown or repeated names."""
        fingers = tuple(fingers)
        bad = [f for f in fingers if f not in self.fingers]
        if bad:
            raise ValueError(f"unknown finger(s) {bad} of hand {self.name!r}; valid names: {', '.join(self.fingers)}")
        if len(set(fingers)) != len(fingers):
            raise ValueError(f"repeated finger names in {fingers}")
        return fingers


@dataclass(frozen=True)
class GraspLayout:
    """A hand's grasp pre-shape of one grasp version: where the object sits and from where the fingers
    approach it. Per finger set, the grasp centre's offset from ``base`` (the hand's grasp centre, m) and
    each finger's approach direction in the VF plane (degrees from +x); per (object, finger set) the
    approach directions that differ (the prism's faces). :mod:`tsigl.tasks.grasps` makes the grasps."""

    centre_offset: dict[tuple[str, ...], tuple[float, float, float]]
    finger_angles: dict[tuple[str, ...], dict[str, float]]
    object_finger_angles: dict[tuple[str, tuple[str, ...]], dict[str, float]]
    mid_range: float = 0.0
    """The pre-shape's pull towards the middle of each joint's range (:func:`tsigl.tasks.grasps.solve_ik`), 0 = none."""
    idle_posture: tuple[tuple[str, tuple[float, ...]], ...] = ()
    """(finger, posture) for fingers outside the grasp that do not hold the controller's default
    (the description's ``idle_posture``), as :attr:`tsigl.tasks.controller.ControllerConfig.idle_posture`."""
    base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The hand's grasp centre, world frame, m, that ``centre_offset`` offsets; not part of :meth:`digest`
    (the grasp files of the Shadow Hand were named before it was a field)."""
    object_yaw: float = 0.0
    """Turn of every object's grasp orientation about the palm normal, degrees. The objects' orientations
    (:data:`tsigl.tasks.grasps.BASE_QUAT`) turn their flat faces to the Shadow Hand's fingers, whose thumb
    approaches from 90 degrees; a hand whose thumb approaches from elsewhere turns them by the difference."""

    def centre(self, fingers: tuple[str, ...]) -> np.ndarray:
        """The grasp centre of ``fingers``, m (world)."""
        return np.array(self.base) + np.array(self.centre_offset[fingers])

    def angles(self, object_name: str, fingers: tuple[str, ...]) -> dict[str, float]:
        return self.object_finger_angles.get((object_name, fingers), self.finger_angles[fingers])

    def digest(self, fingers: tuple[str, ...]) -> list:
        """What of the layout a grasp of ``fingers`` depends on (part of the grasp file's hash)."""
        per_object = sorted((o, a) for (o, f), a in self.object_finger_angles.items() if f == fingers)
        out = [list(self.centre_offset[fingers]), self.finger_angles[fingers], per_object, self.mid_range,
               [[f, list(q)] for f, q in self.idle_posture if f not in fingers]]
        # only when set: the Shadow Hand's grasp files were named before the field existed
        return out + [self.object_yaw] if self.object_yaw else out


__all__ = ["GraspLayout", "HandDescription"]
