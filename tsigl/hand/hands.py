"""The hands tsigl ships, and the descriptions of a user's: look a hand up by name or read its file.

:data:`HANDS` holds the shipped descriptions by name (the Shadow Hand, :data:`SHADOW`);
:func:`hand_description` gives one, or reads a description file (:func:`load_description_file`: JSON
naming a MuJoCo model file and its parts), so every command that builds a task takes ``--hand NAME|FILE``.
:func:`build_hand_spec` builds a hand's torque-controlled model.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import mujoco

from tsigl.hand import constants as C
from tsigl.hand.description import GraspLayout, HandDescription
from tsigl.hand.model import HandConfig, build_mjcf_spec, build_shadow_spec

#: The Shadow Hand of gymnasium-robotics, torque-controlled (:func:`tsigl.hand.model.build_shadow_spec`).
SHADOW = HandDescription(
    name="shadow", fingers=C.FINGERS, finger_joints=C.FINGER_JOINTS, tip_sites=C.TIP_SITES,
    pad_geoms=C.DISTAL_GEOMS,
    finger_bodies={f: tuple(C.PREFIX + b for b in bs) for f, bs in C.FINGER_BODY_PREFIXES.items()},
    torque_limits=C.TORQUE_LIMITS, build=build_shadow_spec, prefix=C.PREFIX, actuator_prefix="tsigl:M_",
    palm_normal=(0.0, 0.0, 1.0), grasp_centre=C.GRASP_CENTRE, idle_posture=C.IDLE_POSTURE,
    grasp_layouts=C.LAYOUTS, seed_posture=C.SEED_POSTURE,
)

#: The fields of a description file (besides "mjcf", the model file, relative to the description).
FILE_FIELDS = ("name", "mjcf", "fingers", "finger_joints", "tip_sites", "pad_geoms", "finger_bodies",
               "torque_limits", "prefix", "palm_normal", "grasp_centre", "idle_posture", "seed_posture",
               "grasp_layouts", "physics", "task_settings", "method_settings")


def load_description_file(path: str | os.PathLike) -> HandDescription:
    """A hand from a description file: JSON with :data:`FILE_FIELDS`, whose ``mjcf`` is the hand's MuJoCo
    model (a path relative to the file). Its joints must be hinge joints named ``prefix + joint``; tsigl
    deletes the model's own actuators and tendons and adds one torque motor per joint at its limit
    (:func:`tsigl.hand.model.build_mjcf_spec`)."""
    p = Path(path)
    where = f"hand description {str(p)!r}"
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{where} is not valid JSON: {e.msg} at line {e.lineno}") from None
    if not isinstance(d, dict):
        raise ValueError(f"{where} must hold a JSON object")
    unknown = sorted(set(d) - set(FILE_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(unknown)}; valid fields: {', '.join(FILE_FIELDS)}")
    missing = [k for k in ("name", "mjcf", "fingers", "finger_joints", "tip_sites", "pad_geoms", "finger_bodies",
                           "torque_limits") if k not in d]
    if missing:
        raise ValueError(f"{where}: missing field(s) {', '.join(missing)}")
    mjcf = (p.parent / d["mjcf"]).resolve()
    if not mjcf.is_file():
        raise FileNotFoundError(f"{where}: no model file at {str(mjcf)!r}")
    kw: dict[str, Any] = {k: d[k] for k in FILE_FIELDS if k in d and k != "mjcf"}
    for k in ("palm_normal", "grasp_centre"):
        if k in kw:
            kw[k] = tuple(kw[k])
    try:
        kw["torque_limits"] = {j: float(v) for j, v in kw["torque_limits"].items()}
    except (TypeError, ValueError, AttributeError):
        raise ValueError(f"{where}: torque_limits must map joint names to numbers") from None
    if "grasp_layouts" in kw:
        kw["grasp_layouts"] = _layouts_from_file(kw["grasp_layouts"], tuple(kw.get("grasp_centre", (0, 0, 0))), where)

    # what the grasps depend on: the model and the description, less the task settings (the screen hashes those)
    made_of = json.dumps({k: v for k, v in d.items() if k not in ("task_settings", "method_settings")},
                         sort_keys=True).encode()
    kw["source_digest"] = hashlib.sha1(made_of + b"\0" + mjcf.read_bytes()).hexdigest()[:12]
    try:
        return HandDescription(build=functools.partial(build_mjcf_spec, mjcf), **kw)
    except TypeError as e:
        raise ValueError(f"{where}: {e}") from None


def _layouts_from_file(d: Any, base: tuple[float, float, float], where: str) -> dict[int, GraspLayout]:
    """A description file's ``grasp_layouts``: {version: {"centre_offset": {"th,ff,mf": [x, y, z]},
    "finger_angles": {"th,ff,mf": {"th": 90, ...}}, "mid_range": 0.2, "object_yaw": 90}}, a finger set named by
    its fingers joined with commas."""
    def fingers(key: str) -> tuple[str, ...]:
        return tuple(f.strip() for f in key.split(","))

    out = {}
    try:
        for v, lay in d.items():
            out[int(v)] = GraspLayout(
                centre_offset={fingers(k): tuple(float(x) for x in o) for k, o in lay.get("centre_offset", {}).items()},
                finger_angles={fingers(k): {f: float(a) for f, a in angles.items()}
                               for k, angles in lay["finger_angles"].items()},
                object_finger_angles={}, mid_range=float(lay.get("mid_range", 0.0)), base=base,
                object_yaw=float(lay.get("object_yaw", 0.0)))
    except (TypeError, ValueError, KeyError, AttributeError) as e:
        raise ValueError(f"{where}: grasp_layouts must map a version to its centre_offset and finger_angles per "
                         f"finger set ({type(e).__name__}: {e})") from None
    for v, lay in out.items():
        missing = [fs for fs in lay.finger_angles if fs not in lay.centre_offset]
        if missing:
            raise ValueError(f"{where}: grasp layout {v} has no centre_offset for finger set(s) {missing}")
    return out


#: Where the hands shipped as data (a model file and its description) lie: ``NAME/NAME.json``.
HANDS_DIR = Path(__file__).resolve().parent.parent / "data" / "hands"


def _packaged(name: str) -> HandDescription:
    return load_description_file(HANDS_DIR / name / f"{name}.json")


#: The hands tsigl ships, by name: the Shadow Hand, then every ``HANDS_DIR/NAME/NAME.json`` (the LEAP hand:
#: MuJoCo Playground's model, see ``tsigl/data/hands/leap/NOTICE.md``). A hand ships as its folder alone.
HANDS: dict[str, HandDescription] = {"shadow": SHADOW} | {
    d.name: _packaged(d.name) for d in sorted(HANDS_DIR.iterdir()) if (d / f"{d.name}.json").is_file()}


#: The hand of every task that names none.
DEFAULT_HAND = "shadow"

#: Description files read so far, by (resolved path, modification time).
_FILE_CACHE: dict[tuple[str, float], tuple[HandDescription, Path, float]] = {}


def is_description_file(ident: str) -> bool:
    """Whether ``ident`` names a description file rather than a shipped hand."""
    return isinstance(ident, str) and ident.endswith(".json")


def hand_description(ident: str | HandDescription = DEFAULT_HAND) -> HandDescription:
    """The description of the shipped hand ``ident`` (:data:`HANDS`), or read from the description file
    ``ident`` (a ``.json`` path; :func:`load_description_file`). An unknown name is a one-line error."""
    if isinstance(ident, HandDescription):
        return ident
    if not isinstance(ident, str) or not ident:
        raise ValueError(f"a hand is a name ({', '.join(HANDS)}) or a description .json file, got {ident!r}")
    if is_description_file(ident):
        p = Path(ident)
        if not p.is_file():
            raise FileNotFoundError(f"no hand description file at {ident!r}")
        key = (str(p.resolve()), p.stat().st_mtime)  # an edited file is read again, as is an edited model
        hit = _FILE_CACHE.get(key)
        if hit is None or not hit[1].is_file() or hit[1].stat().st_mtime != hit[2]:
            desc = load_description_file(p)
            mjcf = (p.parent / json.loads(p.read_text())["mjcf"]).resolve()
            hit = _FILE_CACHE[key] = (desc, mjcf, mjcf.stat().st_mtime)
        return hit[0]
    if ident not in HANDS:
        raise ValueError(f"unknown hand {ident!r}; valid hands: {', '.join(HANDS)}, or a description .json file")
    return HANDS[ident]


def build_hand_spec(cfg: HandConfig = HandConfig(), hand: str | HandDescription = DEFAULT_HAND) -> mujoco.MjSpec:
    """The torque-controlled ``hand`` (a description, a shipped hand's name or a description file) as an
    :class:`mujoco.MjSpec`, with no object yet (see :mod:`tsigl.objects`)."""
    hand = hand_description(hand)
    if hand.physics:
        bad = sorted(set(hand.physics) - {f.name for f in dataclasses.fields(HandConfig)})
        if bad:
            raise ValueError(f"hand {hand.name!r}: physics names unknown HandConfig field(s) {', '.join(bad)}")
        cfg = dataclasses.replace(cfg, **hand.physics)
    return hand.build(cfg, hand)


def build_hand_model(cfg: HandConfig = HandConfig(), hand: str | HandDescription = DEFAULT_HAND) -> mujoco.MjModel:
    """Compile the hand alone (no object)."""
    return build_hand_spec(cfg, hand).compile()


__all__ = ["DEFAULT_HAND", "FILE_FIELDS", "HANDS", "SHADOW", "build_hand_model", "build_hand_spec", "hand_description",
           "is_description_file", "load_description_file"]
