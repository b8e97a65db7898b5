"""The Shadow Hand's data: its fingers, joints, actuators, tip sites, grasp centre and idle posture.

The Shadow Hand's :class:`~tsigl.hand.description.HandDescription` (``SHADOW``) is made from these tables;
the rest of tsigl reads a hand through its description, so another hand needs a description of its own,
not an edit here. The object's and the goal marker's names in a scene are here too: they belong to no hand.
"""

from __future__ import annotations

from tsigl.hand.description import GraspLayout

PREFIX = "robot0:"

#: Finger order used throughout tsigl (thumb first, as in the paper: th, ff, mf, rf, lf).
FINGERS: tuple[str, ...] = ("th", "ff", "mf", "rf", "lf")

#: Joints of each finger, proximal to distal, without the ``robot0:`` prefix.
FINGER_JOINTS: dict[str, tuple[str, ...]] = {
    "th": ("THJ4", "THJ3", "THJ2", "THJ1", "THJ0"),
    "ff": ("FFJ3", "FFJ2", "FFJ1", "FFJ0"),
    "mf": ("MFJ3", "MFJ2", "MFJ1", "MFJ0"),
    "rf": ("RFJ3", "RFJ2", "RFJ1", "RFJ0"),
    "lf": ("LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0"),
}

#: Every hand joint, in finger order; one motor is added per entry.
HAND_JOINTS: tuple[str, ...] = tuple(j for f in FINGERS for j in FINGER_JOINTS[f])

#: Largest number of joints of any finger; per-finger arrays are zero-padded to this width.
MAX_FINGER_JOINTS: int = max(len(v) for v in FINGER_JOINTS.values())

#: Wrist joints of the original model; tsigl removes them (they flop under gravity when unactuated).
WRIST_JOINTS: tuple[str, ...] = ("WRJ1", "WRJ0")

#: Fingertip sites at the distal tips (the paper's X_i).
TIP_SITES: dict[str, str] = {f: f"{PREFIX}S_{f}tip" for f in FINGERS}

#: Distal collision geoms, the ones meant to touch the object.
DISTAL_GEOMS: dict[str, str] = {f: f"{PREFIX}C_{f}distal" for f in FINGERS}

#: Bodies of each finger (they get gravity compensation); the knuckle or base body comes first.
FINGER_BODY_PREFIXES: dict[str, tuple[str, ...]] = {
    "th": ("thbase", "thproximal", "thhub", "thmiddle", "thdistal"),
    "ff": ("ffknuckle", "ffproximal", "ffmiddle", "ffdistal"),
    "mf": ("mfknuckle", "mfproximal", "mfmiddle", "mfdistal"),
    "rf": ("rfknuckle", "rfproximal", "rfmiddle", "rfdistal"),
    "lf": ("lfmetacarpal", "lfknuckle", "lfproximal", "lfmiddle", "lfdistal"),
}

#: Torque limits (N·m) from the original position actuators' force ranges. The original J0 joints had
#: no actuator of their own (a tendon coupled them to J1), so each J0 motor takes its J1's limit.
TORQUE_LIMITS: dict[str, float] = {
    **{f"{f}J3": 0.9 for f in ("FF", "MF", "RF", "LF")},
    **{f"{f}J2": 0.9 for f in ("FF", "MF", "RF", "LF")},
    **{f"{f}J1": 0.7245 for f in ("FF", "MF", "RF", "LF")},
    **{f"{f}J0": 0.7245 for f in ("FF", "MF", "RF", "LF")},
    "LFJ4": 0.9,
    "THJ4": 2.3722,
    "THJ3": 1.45,
    "THJ2": 0.99,
    "THJ1": 0.99,
    "THJ0": 0.81,
}

#: The point the Shadow Hand's grasps are centred on, world frame, m: between the thumb and the fingers,
#: above the palm (a grasp layout offsets it per finger set, :mod:`tsigl.tasks.grasps`).
GRASP_CENTRE: tuple[float, float, float] = (0.975, 0.82, 0.20)

#: Curled posture of a finger that does not take part in the grasp (rad, proximal to distal).
IDLE_POSTURE: dict[str, tuple[float, ...]] = {
    "th": (0.0, 0.0, 0.0, 0.0, 0.0),
    "ff": (0.0, 1.4, 1.4, 1.0),
    "mf": (0.0, 1.4, 1.4, 1.0),
    "rf": (0.0, 1.4, 1.4, 1.0),
    "lf": (0.0, 0.0, 1.4, 1.4, 1.0),
}

#: The grasps' pre-shapes (:class:`~tsigl.hand.description.GraspLayout`): where the object sits and from where
#: each finger approaches it, per grasp version; and the postures the inverse kinematics starts from.
#: Version 1 (the first reproduction's grasps, kept so that its runs resume and evaluate as they were).
#: Offset of each finger set's grasp centre from the grasp centre, m. At the grasp centre the four-finger
#: pre-shape leaves the thumb at its limits (THJ4, THJ2 and THJ0 on a limit for the cube, the IK 8.8 mm
#: short); 1 cm along +y puts every thumb joint at least 18 % of its range from a limit. In the task the
#: thumb could then tilt the object about x and y, which it could not before (see the README, skill 3).
CENTRE_OFFSET: dict[tuple[str, ...], tuple[float, float, float]] = {
    ("th", "ff", "mf"): (0.0, 0.0, 0.0),
    ("th", "ff", "mf", "rf"): (0.0, 0.01, 0.0),
}
#: Version 1: approach direction of each finger in the VF plane (degrees from +x, the plane is parallel
#: to the palm).
FINGER_ANGLES: dict[tuple[str, ...], dict[str, float]] = {
    ("th", "ff", "mf"): {"th": 90.0, "ff": 213.0, "mf": 327.0},
    ("th", "ff", "mf", "rf"): {"th": 90.0, "ff": 205.0, "mf": 268.0, "rf": 335.0},
}
#: Per-object overrides of :data:`FINGER_ANGLES`: the prism has three faces, so with four fingers ff and
#: mf share the face at 210 degrees instead of mf pressing on the edge at 270.
OBJECT_FINGER_ANGLES: dict[tuple[str, tuple[str, ...]], dict[str, float]] = {
    ("triangular_prism", ("th", "ff", "mf", "rf")): {"th": 90.0, "ff": 195.0, "mf": 238.0, "rf": 330.0},
}

#: The Shadow Hand's grasp layouts by version (:attr:`tsigl.tasks.grasps.GraspConfig.version`, the task
#: setting ``grasp_version``).
#:
#: - 1: the layout above, the first reproduction's. Its grasps leave the hand little room: ff and mf
#:   approach at 213 and 327 degrees, so their abduction joints FFJ3 and MFJ3 start near the ends of
#:   their ±0.35 rad range and bound the motion across the fingers, and pushing towards the fingers (-y)
#:   or away from the palm (+z) stalls after 1-5 mm (docs/findings/workspace.md).
#: - 2: chosen for workspace by a search over the approach directions and the centre
#:   (docs/findings/workspace.md#grasps-with-room-to-move-grasp-version-2): ff and mf closer to parallel, the object
#:   nearer the thumb (+y) and the palm (-z).
LAYOUTS: dict[int, GraspLayout] = {
    1: GraspLayout(CENTRE_OFFSET, FINGER_ANGLES, OBJECT_FINGER_ANGLES, base=GRASP_CENTRE),
    2: GraspLayout(
        centre_offset={("th", "ff", "mf"): (0.0, 0.015, -0.015), ("th", "ff", "mf", "rf"): (0.0, 0.02, -0.015)},
        finger_angles={("th", "ff", "mf"): {"th": 90.0, "ff": 230.0, "mf": 310.0},
                       ("th", "ff", "mf", "rf"): {"th": 90.0, "ff": 232.0, "mf": 270.0, "rf": 308.0}},
        object_finger_angles=dict(OBJECT_FINGER_ANGLES),
        mid_range=0.2,
        # curled, the idle ring finger's proximal phalanx touches objects held this near the palm (the
        # bottle in 7 of 8 grasps); straight, it is 14 mm or more from every catalog object
        idle_posture=(("rf", (0.0, 0.0, 0.0, 0.0)),),
        base=GRASP_CENTRE,
    ),
}

#: Pre-shape seeds for the inverse kinematics: th, ff, mf hold a 2 cm cylinder at the grasp centre (found
#: by inverse kinematics on the hand); rf mirrors ff.
SEED_POSTURE: dict[str, tuple[float, ...]] = {
    "th": (1.027, 1.109, -0.189, 0.251, -0.020),
    "ff": (0.270, 0.499, 0.020, 0.973),
    "mf": (-0.189, 0.340, 0.524, 0.707),
    "rf": (-0.300, 0.400, 0.500, 0.800),
    "lf": (0.0, 0.0, 1.4, 1.4, 1.0),
}

OBJECT_BODY = "object"
OBJECT_GEOM = "object"
OBJECT_JOINT = "object:joint"
GOAL_BODY = "goal"


def actuator_name(joint: str) -> str:
    """Name of the tsigl motor that drives ``joint`` (given without prefix)."""
    return f"tsigl:M_{joint}"
