"""Object kinds as shape classes: one class per kind, registered by its kind name in :data:`SHAPES`.

A shape holds everything about an object that depends on its kind: its geometry in the body frame (the
centre of the shape at the origin), the check of its sizes with its one-line errors, the fields it takes
in an object file, the geom it adds to a MuJoCo spec, its support point along a direction (the grasp
generator's widths and reach come from it) and what of it the grasp cache has to hash. Nothing outside
this module switches on a kind: :mod:`tsigl.objects` and the grasps ask the object's shape.

Kinds: ``box`` (size = half extents x, y, z), ``cylinder`` (radius, half height; axis along z),
``sphere`` (radius) and ``mesh`` (a convex solid given by its vertices; its sizes only describe it).

Adding a kind is one class here: derive from :class:`Shape`, set ``kind``, ``size_text`` and
``size_count``, implement ``half_extents``, ``support`` and ``add_geom`` (and ``from_file`` where the
object file gives more than ``size``), and decorate it with :func:`register_shape`.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import ClassVar

import mujoco
import numpy as np

#: The registered kinds, by kind name, in the order they were registered.
SHAPES: dict[str, type[Shape]] = {}


def register_shape(cls: type[Shape]) -> type[Shape]:
    """Class decorator: register the shape class ``cls`` under its ``kind``."""
    if not (isinstance(cls, type) and issubclass(cls, Shape)):
        raise ValueError(f"a shape class derives from Shape, got {cls!r}")
    if not isinstance(cls.kind, str) or not cls.kind or cls.kind in SHAPES:
        raise ValueError(f"shape kind must be a new non-empty name, got {cls.kind!r}")
    SHAPES[cls.kind] = cls
    return cls


def shape_class(kind, where: str = "object") -> type[Shape]:
    """The shape class of ``kind``; an unknown kind raises a one-line ``ValueError`` listing the kinds."""
    if not isinstance(kind, str) or kind not in SHAPES:
        raise ValueError(f"{where}: unknown kind {kind!r}; valid kinds: {', '.join(sorted(SHAPES))}")
    return SHAPES[kind]


def make_shape(kind, size, vertices: np.ndarray | None = None, where: str = "object") -> Shape:
    """The shape of kind ``kind`` with ``size`` (and, for a mesh, ``vertices``), checked."""
    return shape_class(kind, where)(size, vertices, where)


def file_fields() -> tuple[str, ...]:
    """Every object-file field that some kind takes for its geometry, in the registry's order."""
    return tuple(dict.fromkeys(f for cls in SHAPES.values() for f in cls.file_fields))


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _direction(d) -> np.ndarray:
    u = np.asarray(d, dtype=float)
    if u.shape != (3,) or not np.isfinite(u).all() or not u.any():
        raise ValueError(f"direction must be 3 finite numbers, not all zero, got {d!r}")
    return u


class Shape:
    """One object kind's geometry in the body frame; lengths in metres. Instances are checked on creation."""

    kind: ClassVar[str] = ""
    #: what ``size`` holds, in words (errors and docs)
    size_text: ClassVar[str] = ""
    #: how many numbers ``size`` holds; None for any number (a mesh's sizes only describe it)
    size_count: ClassVar[int | None] = None
    #: the object-file fields that give this kind's geometry (besides name, kind, mass and friction)
    file_fields: ClassVar[tuple[str, ...]] = ("size",)

    def __init__(self, size, vertices: np.ndarray | None = None, where: str = "object") -> None:
        try:
            size = tuple(float(s) for s in size)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: size of a {self.kind} must be numbers ({self.size_text}), got {size!r}") from None
        n = self.size_count
        if n is not None and len(size) != n:
            raise ValueError(f"{where}: a {self.kind} has {n} size{'s' if n > 1 else ''} ({self.size_text}), "
                             f"got {size}")
        if not size or not all(math.isfinite(s) and s > 0 for s in size):
            raise ValueError(f"{where}: sizes must be positive, got {size}")
        if vertices is not None and "vertices" not in self.file_fields:
            raise ValueError(f"{where}: vertices are for kind mesh, not {self.kind}")
        self.size = size
        self.vertices = vertices

    def __repr__(self) -> str:
        return f"{type(self).__name__}(size={self.size})"

    # ---- the object file ----------------------------------------------------------------------------
    @classmethod
    def check_fields(cls, d: dict, where: str) -> None:
        """Refuse, in one line, any geometry field of ``d`` that this kind does not take."""
        for k in file_fields():
            if k in d and k not in cls.file_fields:
                takers = ", ".join(c.kind for c in SHAPES.values() if k in c.file_fields)
                raise ValueError(f"{where}: {k} is for kind {takers}, not {cls.kind}")

    @classmethod
    def from_file(cls, d: dict, where: str, mesh_file: Path | None = None) -> Shape:
        """The shape an object file's fields ``d`` describe (``size``: :attr:`size_count` numbers, m)."""
        n = cls.size_count
        size = d.get("size")
        if size is None:
            raise ValueError(f"{where}: missing size ({cls.kind}: {cls.size_text}, m)")
        if not (isinstance(size, list) and len(size) == n and all(_is_number(s) for s in size)):
            raise ValueError(f"{where}: size of a {cls.kind} is {n} number{'s' if n > 1 else ''}, {cls.size_text} "
                             f"in m; got {size!r}")
        if not all(math.isfinite(s) and s > 0 for s in size):
            raise ValueError(f"{where}: size must be positive and finite, got {size!r}")
        return cls(tuple(float(s) for s in size), None, where)

    # ---- geometry -----------------------------------------------------------------------------------
    @property
    def half_extents(self) -> np.ndarray:
        """Half extents of the axis-aligned bounding box in the body frame (3,)."""
        raise NotImplementedError

    def support(self, direction) -> np.ndarray:
        """The point of the shape farthest along ``direction`` (3,), in the body frame; on a face, edge or
        ring of such points, one of them."""
        raise NotImplementedError

    def widths(self, rot: np.ndarray) -> np.ndarray:
        """Full widths (3,) along the world axes of the shape turned by the rotation matrix ``rot``
        (body to world)."""
        rot = np.asarray(rot, dtype=float)
        if rot.shape != (3, 3) or not np.isfinite(rot).all():
            raise ValueError(f"rot must be a finite 3x3 rotation matrix, got shape {rot.shape}")
        # a world axis e seen in the body frame is rot.T @ e, the row of rot
        return np.array([u @ (self.support(u) - self.support(-u)) for u in rot])

    def scaled(self, factor: float) -> Shape:
        """The same shape with every length multiplied by ``factor``."""
        if not (_is_number(factor) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"scale factor must be positive, got {factor}")
        verts = None if self.vertices is None else self.vertices * factor
        return type(self)(tuple(s * factor for s in self.size), verts)

    # ---- simulation and cache -----------------------------------------------------------------------
    def add_geom(self, spec: mujoco.MjSpec, geom: mujoco.MjsGeom, name: str) -> None:
        """Give ``geom`` (of a body of ``spec``) this shape: its type and size, or the mesh it draws on;
        ``name`` is the object's (it names any asset added to ``spec``)."""
        raise NotImplementedError

    def geometry_digest(self) -> str | None:
        """What of the geometry ``size`` does not say, for the grasp cache key of an object file: None
        where the kind and sizes describe the shape."""
        return None


@register_shape
class Box(Shape):
    """A box: ``size`` = half extents (x, y, z)."""

    kind = "box"
    size_text = "half extents [x, y, z]"
    size_count = 3

    @property
    def half_extents(self) -> np.ndarray:
        return np.array(self.size, dtype=float)

    def support(self, direction) -> np.ndarray:
        return np.sign(_direction(direction)) * np.array(self.size)

    def add_geom(self, spec: mujoco.MjSpec, geom: mujoco.MjsGeom, name: str) -> None:
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = np.array(self.size)


@register_shape
class Cylinder(Shape):
    """A cylinder along z: ``size`` = (radius, half height)."""

    kind = "cylinder"
    size_text = "[radius, half height]"
    size_count = 2

    @property
    def half_extents(self) -> np.ndarray:
        r, hh = self.size
        return np.array([r, r, hh])

    def support(self, direction) -> np.ndarray:
        u = _direction(direction)
        r, hh = self.size
        rho = math.hypot(u[0], u[1])
        rim = r * u[:2] / rho if rho > 0 else np.zeros(2)
        return np.array([rim[0], rim[1], hh * np.sign(u[2])])

    def add_geom(self, spec: mujoco.MjSpec, geom: mujoco.MjsGeom, name: str) -> None:
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.size = np.array([self.size[0], self.size[1], 0.0])


@register_shape
class Sphere(Shape):
    """A sphere: ``size`` = (radius,)."""

    kind = "sphere"
    size_text = "[radius]"
    size_count = 1

    @property
    def half_extents(self) -> np.ndarray:
        return np.full(3, self.size[0])

    def support(self, direction) -> np.ndarray:
        u = _direction(direction)
        return self.size[0] * u / np.linalg.norm(u)

    def add_geom(self, spec: mujoco.MjSpec, geom: mujoco.MjsGeom, name: str) -> None:
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = np.array([self.size[0], 0.0, 0.0])


@register_shape
class Mesh(Shape):
    """A convex mesh: ``vertices`` (V >= 4, 3) centred on the shape; ``size`` only describes it (the
    parameters the catalog made it from, or a file mesh's half extents)."""

    kind = "mesh"
    size_text = "lengths that describe it"
    size_count = None
    file_fields = ("vertices", "file", "scale")

    def __init__(self, size, vertices: np.ndarray | None = None, where: str = "object") -> None:
        super().__init__(size, None, where)
        v = vertices
        if not isinstance(v, np.ndarray) or v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise ValueError(f"{where}: a mesh needs (V>=4, 3) vertices")
        self.vertices = v

    @classmethod
    def from_file(cls, d: dict, where: str, mesh_file: Path | None = None) -> Shape:
        """``vertices`` ([[x, y, z], ...], m) or ``file`` (OBJ or STL, relative to the object file, whose
        path is ``mesh_file``), times ``scale``; moved so that the convex hull's centroid is the origin."""
        if ("vertices" in d) == ("file" in d):
            raise ValueError(f"{where}: a mesh needs either vertices ([[x, y, z], ...], m) or file (OBJ or STL)")
        scale = 1.0
        if "scale" in d:
            scale = d["scale"]
            if not _is_number(scale) or not (math.isfinite(scale) and scale > 0):
                raise ValueError(f"{where}: scale must be a positive finite number, got {scale!r}")
        if "file" in d:
            verts = mesh_file_vertices(d["file"], mesh_file, where)
        else:
            verts = _vertex_list(d["vertices"], where)
        verts, _ = convex_hull_volume(verts * float(scale), where)
        return cls(tuple(float(v) for v in np.abs(verts).max(axis=0)), verts, where)

    @property
    def half_extents(self) -> np.ndarray:
        return np.abs(self.vertices).max(axis=0)

    def support(self, direction) -> np.ndarray:
        return self.vertices[int(np.argmax(self.vertices @ _direction(direction)))].astype(float)

    def add_geom(self, spec: mujoco.MjSpec, geom: mujoco.MjsGeom, name: str) -> None:
        mesh = spec.add_mesh(name=f"mesh:{name}")
        mesh.uservert = self.vertices.astype(float).ravel().tolist()
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name

    def geometry_digest(self) -> str | None:
        return hashlib.sha1(np.ascontiguousarray(self.vertices, float)).hexdigest()


# ---- meshes: vertices from a list or a file, and their convex hull ------------------------------------
def _vertex_list(v, where: str) -> np.ndarray:
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{where}: vertices must be a list of [x, y, z] points, m")
    if not np.isfinite(arr).all():
        raise ValueError(f"{where}: vertices must be finite numbers")
    return arr


def mesh_file_vertices(name, mesh_file: Path | None, where: str) -> np.ndarray:
    """The vertices of the OBJ or STL file ``mesh_file`` (named ``name`` in its object file), as MuJoCo's
    own mesh loader reads them, in the file's frame."""
    if not isinstance(name, str) or mesh_file is None:
        raise ValueError(f"{where}: file must be the path of an OBJ or STL mesh, relative to the JSON file")
    if mesh_file.suffix.lower() not in (".obj", ".stl"):
        raise ValueError(f"{where}: mesh file {name!r} is not .obj or .stl")
    if not mesh_file.is_file():
        raise FileNotFoundError(f"{where}: mesh file {str(mesh_file)!r} not found")
    raw = mesh_file.read_bytes()
    spec = mujoco.MjSpec()
    # MuJoCo caches decoded files by path and modification time (to the second): handed over as an asset
    # named by its content, an edited file is never read from that cache
    asset = hashlib.sha1(raw).hexdigest() + mesh_file.suffix.lower()
    spec.assets = {asset: raw}
    mesh = spec.add_mesh(name="m", file=asset)
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # an open or non-convex file still loads
    spec.worldbody.add_body().add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m")
    model = _compile(spec, f"{where}: mesh file {name!r}")
    # MuJoCo moves the vertices to the mesh's inertial frame; the geom's pose takes them back to the file's
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[0])
    return model.mesh_vert.astype(float) @ rot.reshape(3, 3).T + model.geom_pos[0]


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as e:  # MuJoCo's message has several lines; its first says what is wrong
        first = next((s for s in str(e).splitlines() if s.strip()), str(e)).removeprefix("Error: ")
        first = first.split(". Consider")[0]  # MuJoCo's advice to use a primitive geom does not apply here
        raise ValueError(f"{what}: {first}") from None


def convex_hull_volume(verts: np.ndarray, where: str = "mesh") -> tuple[np.ndarray, float]:
    """``verts`` moved so that the centroid of their convex hull is the origin, and the hull's volume (m³).

    MuJoCo computes the hull (as it does for every mesh it collides): a solid of density 1 made of it has
    its centre of mass at the hull's centroid and a mass equal to its volume. Too few or degenerate
    (coplanar, collinear, coincident) vertices raise ``ValueError``.
    """
    verts = np.asarray(verts, dtype=float)
    if verts.ndim != 2 or verts.shape[1] != 3 or not np.isfinite(verts).all():
        raise ValueError(f"{where}: vertices must be a finite (V, 3) array, got shape {verts.shape}")
    if len(verts) < 4:
        raise ValueError(f"{where}: a mesh needs at least 4 vertices that are not coplanar, got {len(verts)}")
    spec = mujoco.MjSpec()
    spec.add_mesh(name="m", uservert=verts.ravel().tolist())
    spec.worldbody.add_body().add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", density=1.0)
    model = _compile(spec, f"{where}: degenerate mesh")
    volume = float(model.body_mass[1])
    # nearly coplanar points compile (MuJoCo refuses only exactly flat ones) into a sliver with no volume
    if volume <= 1e-6 * float(np.ptp(verts, axis=0).max()) ** 3:
        raise ValueError(f"{where}: degenerate mesh: its vertices are (nearly) coplanar, volume {volume:.3g} m^3")
    return verts - model.body_ipos[1], volume
