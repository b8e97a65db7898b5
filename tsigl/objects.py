"""The object catalog: training primitives with size ranges, and the evaluation set.

Training primitives (paper §4.1.1): ``cube``, ``cuboid``, ``cylinder``, ``cone``. Each has a size range;
:func:`sample_object` draws one size, :func:`get_object` gives the nominal (mid-range) one.

Evaluation objects keep YCB proportions, scaled so that the grasped width fits the three-finger grasp
workspace of this hand (about 40 mm between thumb and fingers: at the grasp centre the thumb's THJ4 and
THJ2 reach their limits, and inverse kinematics misses a 2.5 cm radius by 6 mm):

============== =============================== ====== ===========================================
name           YCB source (real size)          scale  model
============== =============================== ====== ===========================================
tuna_can       007 tuna fish can, ⌀86 × 34 mm   0.5    cylinder ⌀43 × 17 mm, 21 g
spam_can       010 potted meat can, 50×97×82 mm 0.45   box 22.5 × 43.7 × 36.9 mm, 31 g
triangular_    (no YCB id) equilateral prism    –      convex mesh, side 45 mm, length 30 mm, 35 g
prism
mustard_bottle 006 mustard bottle, 58×95×190 mm 0.4    convex elliptic cylinder 23 × 38 × 76 mm, 39 g
============== =============================== ====== ===========================================

Masses of the YCB objects scale with volume: the YCB mass (171 g, 340 g, 603 g) times scale³. The
prism's 35 g is ours (a wooden prism of that size). The paper gives no masses. The cone, prism and bottle are convex meshes
generated here, in code.

An object's kind is a shape class of :mod:`tsigl.shapes`, which holds all that depends on it; nothing here
switches on a kind.

Objects nobody tuned on come from JSON files (:func:`load_object_file`; schema in docs/cli.md, "Your own
objects"). Such an object's identifier, wherever object names go (``--objects``, ``TaskConfig.objects``, a
run's config.json, a Ray task), is the file's absolute path: :func:`get_object` reads the file on demand in
whichever process asks, so nothing but the string has to travel.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from tsigl.hand import constants as C
from tsigl.hand.description import HandDescription
from tsigl.hand.hands import DEFAULT_HAND, build_hand_spec, hand_description
from tsigl.hand.model import HandConfig, add_tip_contact_sensors
from tsigl.shapes import Shape, file_fields, make_shape, shape_class
from tsigl.shapes import convex_hull_volume as convex_hull_volume  # part of this module's interface


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object. Lengths in metres, mass in kg; the body frame is at the centre of the shape."""

    name: str
    kind: str
    """A kind registered in :data:`tsigl.shapes.SHAPES`, whose class says what ``size`` holds, e.g. "box" (half
    extents x, y, z), "cylinder" (radius, half height) or "mesh" (sizes that describe it; the vertices are it)."""
    size: tuple[float, ...]
    mass: float
    friction: float = 1.0
    """Nominal sliding friction coefficient with the fingertips (randomized per env by the simulator)."""
    vertices: np.ndarray | None = field(default=None, compare=False, repr=False)
    """(V, 3) vertices of a convex mesh, for kind "mesh"."""

    def __post_init__(self) -> None:
        self.shape  # noqa: B018 (builds the shape, which checks the kind, sizes and vertices)
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"object {self.name!r}: mass must be positive, got {self.mass}")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"object {self.name!r}: friction must be positive, got {self.friction}")

    @functools.cached_property
    def shape(self) -> Shape:
        """The object's geometry: everything that depends on its kind (:mod:`tsigl.shapes`)."""
        return make_shape(self.kind, self.size, self.vertices, where=f"object {self.name!r}")

    @property
    def half_extents(self) -> np.ndarray:
        """Half extents of the axis-aligned bounding box in the body frame (3,)."""
        return self.shape.half_extents

    def scaled(self, factor: float) -> ObjectSpec:
        """The same object with every length multiplied by ``factor`` (mass kept)."""
        s = self.shape.scaled(factor)
        return dataclasses.replace(self, size=s.size, vertices=s.vertices)


def frustum_vertices(r_bottom: float, r_top: float, half_height: float, segments: int = 24) -> np.ndarray:
    """Vertices of a (truncated) cone along z, bottom at -half_height; ``r_top = 0`` gives a true cone."""
    ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    bottom = np.column_stack([r_bottom * ring, np.full(segments, -half_height)])
    top = np.array([[0.0, 0.0, half_height]]) if r_top == 0 else np.column_stack(
        [r_top * ring, np.full(segments, half_height)])
    verts = np.vstack([bottom, top])
    # Put the origin at the volume centroid so the body frame is the centre of mass.
    h = 2 * half_height
    zc = h * (r_bottom**2 + 2 * r_bottom * r_top + 3 * r_top**2) / (4 * (r_bottom**2 + r_bottom * r_top + r_top**2))
    verts[:, 2] -= zc - half_height
    return verts


def prism_vertices(side: float, half_length: float) -> np.ndarray:
    """Equilateral triangular prism along z, its triangle centroid on the z axis."""
    rc = side / math.sqrt(3.0)  # circumradius
    ang = np.pi / 2 + np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    tri = np.stack([rc * np.cos(ang), rc * np.sin(ang)], axis=1)
    return np.vstack([np.column_stack([tri, np.full(3, z)]) for z in (-half_length, half_length)])


def elliptic_cylinder_vertices(ax: float, ay: float, half_height: float, segments: int = 24) -> np.ndarray:
    """Convex elliptic cylinder along z with semi-axes ``ax``, ``ay``."""
    # half-segment offset: the axes cross faces, not edges (a fingertip on an edge rolls off it)
    ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False) + np.pi / segments
    ring = np.stack([ax * np.cos(ang), ay * np.sin(ang)], axis=1)
    return np.vstack([np.column_stack([ring, np.full(segments, z)]) for z in (-half_height, half_height)])


# ---- training primitives: name -> {parameter: (low, high)} (m, kg) -------------------------------------
PRIMITIVE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "cube": {"half_side": (0.016, 0.021), "mass": (0.03, 0.07)},
    "cuboid": {"half_x": (0.016, 0.021), "half_y": (0.022, 0.030), "half_z": (0.012, 0.018), "mass": (0.03, 0.07)},
    "cylinder": {"radius": (0.016, 0.022), "half_height": (0.015, 0.025), "mass": (0.03, 0.07)},
    "cone": {"r_bottom": (0.020, 0.024), "r_top": (0.010, 0.013), "half_height": (0.015, 0.020),
             "mass": (0.03, 0.06)},
}


def _primitive(name: str, p: dict[str, float]) -> ObjectSpec:
    if name == "cube":
        s = p["half_side"]
        return ObjectSpec(name, "box", (s, s, s), p["mass"])
    if name == "cuboid":
        return ObjectSpec(name, "box", (p["half_x"], p["half_y"], p["half_z"]), p["mass"])
    if name == "cylinder":
        return ObjectSpec(name, "cylinder", (p["radius"], p["half_height"]), p["mass"])
    verts = frustum_vertices(p["r_bottom"], p["r_top"], p["half_height"])
    return ObjectSpec(name, "mesh", (p["r_bottom"], p["r_top"], p["half_height"]), p["mass"], vertices=verts)


def _evaluation() -> dict[str, ObjectSpec]:
    return {
        "tuna_can": ObjectSpec("tuna_can", "cylinder", (0.0215, 0.0085), 0.171 * 0.5**3),
        "spam_can": ObjectSpec("spam_can", "box", (0.01125, 0.02183, 0.01845), 0.340 * 0.45**3),
        "triangular_prism": ObjectSpec("triangular_prism", "mesh", (0.045, 0.015), 0.035,
                                       vertices=prism_vertices(0.045, 0.015)),
        "mustard_bottle": ObjectSpec("mustard_bottle", "mesh", (0.019, 0.0116, 0.038), 0.603 * 0.4**3,
                                     vertices=elliptic_cylinder_vertices(0.019, 0.0116, 0.038)),
    }


#: Contact softness of the object (MuJoCo solref/solimp); see :func:`add_object`.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)

EVALUATION_OBJECTS: tuple[str, ...] = ("tuna_can", "spam_can", "triangular_prism", "mustard_bottle")
TRAINING_OBJECTS: tuple[str, ...] = tuple(PRIMITIVE_RANGES)
ALL_OBJECTS: tuple[str, ...] = TRAINING_OBJECTS + EVALUATION_OBJECTS


def _check_name(name: str) -> None:
    if name not in ALL_OBJECTS and not is_object_file(name):
        raise ValueError(f"unknown object {name!r}; valid names: {', '.join(ALL_OBJECTS)}, or the path of an "
                         f"object's {OBJECT_FILE_SUFFIX} file")


def get_object(name: str) -> ObjectSpec:
    """The object ``name``: an evaluation object, a training primitive at the middle of its size range, or
    the object described by the JSON file at the path ``name`` (:func:`load_object_file`)."""
    _check_name(name)
    if is_object_file(name):
        return load_object_file(name)
    if name in PRIMITIVE_RANGES:
        return _primitive(name, {k: 0.5 * (lo + hi) for k, (lo, hi) in PRIMITIVE_RANGES[name].items()})
    return _evaluation()[name]


def sample_object(name: str, rng: np.random.Generator) -> ObjectSpec:
    """A training primitive with sizes and mass drawn uniformly from its ranges (evaluation objects are fixed)."""
    _check_name(name)
    if name not in PRIMITIVE_RANGES:  # evaluation objects and object files have one size
        return get_object(name)
    return _primitive(name, {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in PRIMITIVE_RANGES[name].items()})


def resolve_objects(names: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Expand "eval", "train" and "all" and validate a comma list or sequence of object names and object
    files; a file is loaded and checked here, and its identifier becomes its absolute path."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    out: list[str] = []
    for n in names:
        if n == "eval":
            out.extend(EVALUATION_OBJECTS)
        elif n == "train":
            out.extend(TRAINING_OBJECTS)
        elif n == "all":
            out.extend(ALL_OBJECTS)
        elif is_object_file(n):
            out.append(object_file_id(n))
            load_object_file(n)  # every error of the file now, before any work starts
        else:
            _check_name(n)
            out.append(n)
    if not out:
        raise ValueError("no object names given")
    return tuple(dict.fromkeys(out))


# ---- objects described by a JSON file ------------------------------------------------------------------
#: An ``--objects`` entry ending in this is the path of an object file, anything else a catalog name.
OBJECT_FILE_SUFFIX = ".json"
#: The fields of an object file: name, kind, the geometry fields of the kinds (:mod:`tsigl.shapes`), mass, friction.
OBJECT_FILE_FIELDS = ("name", "kind", *file_fields(), "mass", "friction")
#: The grasp workspace, as half extents (m) of the object's bounding box in the grasp: y points from the
#: fingers to the thumb, x across the fingers, z along the palm normal (the object's body frame as given).
#: Measured by generating grasps of boxes, cubes and cylinders swept through sizes with three and with four
#: fingers: beyond these bounds no grasp is found (the fingers wrap into the object or slide off it). Inside
#: them grasps usually are; the grasp generation decides, and says so where it finds none.
GRASP_HALF_EXTENT_RANGE: dict[str, tuple[float, float]] = {"x": (0.004, 0.060), "y": (0.005, 0.035),
                                                           "z": (0.003, 0.030)}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")
_loaded: dict[tuple[str, str], ObjectSpec] = {}


def is_object_file(ident: str) -> bool:
    """Whether an object identifier names a JSON object file rather than a catalog object."""
    return isinstance(ident, str) and ident.lower().endswith(OBJECT_FILE_SUFFIX)


def object_file_id(path: str | os.PathLike) -> str:
    """The identifier of an object file: its absolute path, so that a config holding it (a run's
    config.json, a Ray worker's task) finds the same file from any working directory."""
    return str(Path(path).expanduser().absolute())


def object_label(ident: str) -> str:
    """A short name of an object for file names and tables: the catalog name, or the file object's name."""
    return get_object(ident).name if is_object_file(ident) else ident


def load_object_file(path: str | os.PathLike) -> ObjectSpec:
    """The :class:`ObjectSpec` described by the JSON file at ``path`` (schema in docs/cli.md, "Your own
    objects"). Every problem raises a one-line ``ValueError`` (``FileNotFoundError`` for a missing file).

    Loaded on demand in whichever process asks (the identifier is the path, not the object), and memoized
    on the file's bytes, so an edited file is read again.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"object file {str(path)!r} not found")
    raw = p.read_bytes()
    key = (str(p.absolute()), hashlib.sha1(raw).hexdigest())
    mesh_file = None
    try:
        d = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"object file {str(path)!r}: malformed JSON: {e}") from None
    if isinstance(d, dict) and isinstance(d.get("file"), str):
        mesh_file = p.parent / d["file"]
        if mesh_file.is_file():  # the mesh's bytes are part of what the object is
            key += (hashlib.sha1(mesh_file.read_bytes()).hexdigest(),)
    if key not in _loaded:
        _loaded[key] = _parse_object(d, p, mesh_file)
    return _loaded[key]


def _parse_object(d, path: Path, mesh_file: Path | None) -> ObjectSpec:
    where = f"object file {str(path)!r}"
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object {{...}}, got {type(d).__name__}")
    unknown = sorted(set(d) - set(OBJECT_FILE_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(unknown)}; valid fields: {', '.join(OBJECT_FILE_FIELDS)}")
    name = d.get("name", path.stem)
    if not isinstance(name, str) or not _NAME.fullmatch(name) or is_object_file(name):
        raise ValueError(f"{where}: name must be letters, digits and _.+- (not ending in .json), got {name!r}")
    if name in ALL_OBJECTS or name in ("train", "eval", "all"):
        raise ValueError(f"{where}: name {name!r} is taken by the catalog; give the object another name")
    where = f"object {name!r} ({path})"
    cls = shape_class(d.get("kind"), where)
    mass, friction = _positive(d, "mass", where), _positive(d, "friction", where)
    cls.check_fields(d, where)
    shape = cls.from_file(d, where, mesh_file)
    spec = ObjectSpec(name, cls.kind, shape.size, mass, friction, vertices=shape.vertices)
    check_grasp_workspace(spec, where)
    return spec


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _positive(d: dict, key: str, where: str) -> float:
    if key not in d:
        raise ValueError(f"{where}: missing {key}")
    v = d[key]
    if not _is_number(v) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{where}: {key} must be a positive finite number, got {v!r}")
    return float(v)


def check_grasp_workspace(obj: ObjectSpec, where: str | None = None) -> None:
    """Raise ``ValueError`` if ``obj``'s bounding box, in the grasp's orientation (the body frame as given),
    lies outside :data:`GRASP_HALF_EXTENT_RANGE`: the message names the axis and the range that works."""
    where = where or f"object {obj.name!r}"
    half = obj.half_extents
    for axis, h in zip("xyz", half):
        lo, hi = GRASP_HALF_EXTENT_RANGE[axis]
        if not lo <= h <= hi:
            raise ValueError(f"{where}: too {'small' if h < lo else 'large'} for the hand's grasp workspace: "
                             f"{workspace_text(axis, h)}")


def workspace_text(axis: str | None = None, half: float | None = None) -> str:
    """The grasp workspace in words (full widths in mm), with the object's width along ``axis`` if given."""
    names = {"x": "across the fingers (x)", "y": "between thumb and fingers (y)", "z": "along the palm normal (z)"}
    have = f"its width {names[axis]} is {2e3 * half:.0f} mm; " if axis else ""
    ranges = ", ".join(f"{names[a]} {2e3 * lo:.0f}-{2e3 * hi:.0f} mm" for a, (lo, hi) in GRASP_HALF_EXTENT_RANGE.items())
    return f"{have}the hand grasps objects of width {ranges}"


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec, pos=C.GRASP_CENTRE, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    """Add ``obj`` as a free body named ``object`` and a translucent, non-colliding ``goal`` marker."""
    body = spec.worldbody.add_body(name=C.OBJECT_BODY, pos=list(pos), quat=list(quat))
    body.add_freejoint(name=C.OBJECT_JOINT)
    geom = body.add_geom(name=C.OBJECT_GEOM)
    obj.shape.add_geom(spec, geom, obj.name)
    geom.mass = obj.mass
    # priority makes the object's friction (randomized per env) the one used in every fingertip contact
    geom.priority = 1
    geom.friction = np.array([obj.friction, 0.005, 0.0001])
    geom.condim = 4
    # Stiff contacts: the default solref (0.02 s) lets a 5 N fingertip force sink 2-3 mm into the object;
    # 0.004 s (2 physics steps, MuJoCo's stability limit) with a high impedance keeps it under 1 mm.
    geom.solref = np.array(CONTACT_SOLREF)
    geom.solimp = np.array(CONTACT_SOLIMP)
    geom.rgba = np.array([0.85, 0.55, 0.2, 1.0])
    body.add_site(name="object:center", size=[0.002, 0.002, 0.002], rgba=[1, 0, 0, 0])

    goal = spec.worldbody.add_body(name=C.GOAL_BODY, pos=list(pos), quat=list(quat), mocap=True)
    marker = goal.add_geom(name="goal:marker")
    marker.type = geom.type
    marker.size = geom.size
    marker.meshname = geom.meshname  # empty but for a mesh
    marker.contype = 0
    marker.conaffinity = 0
    marker.group = 2
    marker.rgba = np.array([0.2, 0.8, 0.3, 0.35])
    marker.density = 0.0
    marker.mass = 0.0


def build_scene(obj: ObjectSpec | str, hand: HandConfig = HandConfig(), pos=C.GRASP_CENTRE,
                quat=(1.0, 0.0, 0.0, 0.0), description: str | HandDescription = DEFAULT_HAND) -> mujoco.MjModel:
    """Compile the hand ``description`` (default the Shadow Hand) under the physics ``hand`` with ``obj`` placed
    at ``pos``/``quat`` (world frame)."""
    if isinstance(obj, str):
        obj = get_object(obj)
    description = hand_description(description)
    spec = build_hand_spec(hand, description)
    add_object(spec, obj, pos, quat)
    add_tip_contact_sensors(spec, description)
    return spec.compile()
