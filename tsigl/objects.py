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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from tsigl.hand import constants as C
from tsigl.hand.model import HandConfig, add_tip_contact_sensors, build_hand_spec


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object. Lengths in metres, mass in kg; the body frame is at the centre of the shape."""

    name: str
    kind: str
    """"box" (size = half extents x, y, z), "cylinder" (size = radius, half height) or "mesh"."""
    size: tuple[float, ...]
    mass: float
    friction: float = 1.0
    """Nominal sliding friction coefficient with the fingertips (randomized per env by the simulator)."""
    vertices: np.ndarray | None = field(default=None, compare=False, repr=False)
    """(V, 3) vertices of a convex mesh, for kind "mesh"."""

    def __post_init__(self) -> None:
        if self.kind not in ("box", "cylinder", "mesh"):
            raise ValueError(f"object kind must be box, cylinder or mesh, got {self.kind!r}")
        if not all(math.isfinite(s) and s > 0 for s in self.size):
            raise ValueError(f"object {self.name!r}: sizes must be positive, got {self.size}")
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"object {self.name!r}: mass must be positive, got {self.mass}")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"object {self.name!r}: friction must be positive, got {self.friction}")
        if self.kind == "mesh":
            v = self.vertices
            if v is None or v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
                raise ValueError(f"object {self.name!r}: a mesh needs (V>=4, 3) vertices")

    @property
    def half_extents(self) -> np.ndarray:
        """Half extents of the axis-aligned bounding box in the body frame (3,)."""
        if self.kind == "box":
            return np.array(self.size, dtype=float)
        if self.kind == "cylinder":
            r, hh = self.size
            return np.array([r, r, hh])
        return np.abs(self.vertices).max(axis=0)

    def scaled(self, factor: float) -> ObjectSpec:
        """The same object with every length multiplied by ``factor`` (mass kept)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"scale factor must be positive, got {factor}")
        verts = None if self.vertices is None else self.vertices * factor
        return dataclasses.replace(self, size=tuple(s * factor for s in self.size), vertices=verts)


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
    if name not in ALL_OBJECTS:
        raise ValueError(f"unknown object {name!r}; valid names: {', '.join(ALL_OBJECTS)}")


def get_object(name: str) -> ObjectSpec:
    """The object ``name``: an evaluation object, or a training primitive at the middle of its size range."""
    _check_name(name)
    if name in PRIMITIVE_RANGES:
        return _primitive(name, {k: 0.5 * (lo + hi) for k, (lo, hi) in PRIMITIVE_RANGES[name].items()})
    return _evaluation()[name]


def sample_object(name: str, rng: np.random.Generator) -> ObjectSpec:
    """A training primitive with sizes and mass drawn uniformly from its ranges (evaluation objects are fixed)."""
    _check_name(name)
    if name not in PRIMITIVE_RANGES:
        return get_object(name)
    return _primitive(name, {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in PRIMITIVE_RANGES[name].items()})


def resolve_objects(names: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Expand "eval", "train" and "all" and validate a comma list or sequence of object names."""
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
        else:
            _check_name(n)
            out.append(n)
    if not out:
        raise ValueError("no object names given")
    return tuple(dict.fromkeys(out))


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec, pos=(0.975, 0.82, 0.20), quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    """Add ``obj`` as a free body named ``object`` and a translucent, non-colliding ``goal`` marker."""
    body = spec.worldbody.add_body(name=C.OBJECT_BODY, pos=list(pos), quat=list(quat))
    body.add_freejoint(name=C.OBJECT_JOINT)
    geom = body.add_geom(name=C.OBJECT_GEOM)
    if obj.kind == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = np.array(obj.size)
    elif obj.kind == "cylinder":
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.size = np.array([obj.size[0], obj.size[1], 0.0])
    else:
        mesh = spec.add_mesh(name=f"mesh:{obj.name}")
        mesh.uservert = obj.vertices.astype(float).ravel().tolist()
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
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
    if obj.kind == "mesh":
        marker.meshname = geom.meshname
    marker.contype = 0
    marker.conaffinity = 0
    marker.group = 2
    marker.rgba = np.array([0.2, 0.8, 0.3, 0.35])
    marker.density = 0.0
    marker.mass = 0.0


def build_scene(obj: ObjectSpec | str, hand: HandConfig = HandConfig(), pos=(0.975, 0.82, 0.20),
                quat=(1.0, 0.0, 0.0, 0.0)) -> mujoco.MjModel:
    """Compile the hand with ``obj`` placed at ``pos``/``quat`` (world frame)."""
    if isinstance(obj, str):
        obj = get_object(obj)
    spec = build_hand_spec(hand)
    add_object(spec, obj, pos, quat)
    add_tip_contact_sensors(spec)
    return spec.compile()
