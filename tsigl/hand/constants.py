"""The Shadow Hand's data: its fingers, joints, actuators, tip sites, grasp centre and idle posture.

The Shadow Hand's :class:`~tsigl.hand.description.HandDescription` (``SHADOW``) is made from these tables;
the rest of tsigl reads a hand through its description, so another hand needs a description of its own,
not an edit here. The object's and the goal marker's names in a scene are here too: they belong to no hand.
"""

from __future__ import annotations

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

OBJECT_BODY = "object"
OBJECT_GEOM = "object"
OBJECT_JOINT = "object:joint"
GOAL_BODY = "goal"


def actuator_name(joint: str) -> str:
    """Name of the tsigl motor that drives ``joint`` (given without prefix)."""
    return f"tsigl:M_{joint}"


def check_fingers(fingers: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Return ``fingers`` as a tuple, raising ``ValueError`` on unknown or repeated names."""
    fingers = tuple(fingers)
    bad = [f for f in fingers if f not in FINGERS]
    if bad:
        raise ValueError(f"unknown finger(s) {bad}; valid names: {', '.join(FINGERS)}")
    if len(set(fingers)) != len(fingers):
        raise ValueError(f"repeated finger names in {fingers}")
    return fingers
