"""Object kinds as shape classes: each shape's geometry against hand-computed values, the one-line error
of an unknown kind (ObjectSpec and object file), the sphere kind from its example file to a compiled scene,
and the grasp cache keys of the existing kinds pinned to their values from before the shape classes."""

import hashlib
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tsigl.hand import constants as C
from tsigl.objects import OBJECT_FILE_FIELDS, ObjectSpec, build_scene, get_object, load_object_file, object_file_id
from tsigl.shapes import SHAPES, Box, Cylinder, Mesh, Shape, Sphere, make_shape, register_shape

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "objects"
TETRA = np.array([[0.01, 0.0, -0.005], [-0.005, 0.01, -0.005], [-0.005, -0.01, -0.005], [0.0, 0.0, 0.015]])
BRICK = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float) * [0.016, 0.012, 0.01]


# ---- geometry -----------------------------------------------------------------------------------------
def test_box_support_is_the_corner_on_the_directions_side():
    box = Box((0.01, 0.02, 0.03))
    np.testing.assert_array_equal(box.support((1.0, -2.0, 0.5)), [0.01, -0.02, 0.03])
    np.testing.assert_array_equal(box.support((-3.0, 0.1, -0.1)), [-0.01, 0.02, -0.03])
    np.testing.assert_array_equal(box.half_extents, [0.01, 0.02, 0.03])


def test_cylinder_support_is_on_the_rim_of_the_cap_the_direction_points_to():
    cyl = Cylinder((0.02, 0.015))
    # (3, 4) in the plane: the rim point 0.02 * (0.6, 0.8); pointing down: the bottom cap
    np.testing.assert_allclose(cyl.support((3.0, 4.0, -1.0)), [0.012, 0.016, -0.015], atol=1e-15)
    np.testing.assert_allclose(cyl.support((0.0, 0.0, 2.0)), [0.0, 0.0, 0.015])
    np.testing.assert_array_equal(cyl.half_extents, [0.02, 0.02, 0.015])


def test_sphere_support_is_the_centre_plus_radius_times_the_unit_direction():
    ball = Sphere((0.02,))
    d = np.array([1.0, -2.0, 2.0])  # |d| = 3
    np.testing.assert_allclose(ball.support(d), 0.02 * d / 3.0, atol=1e-15)
    np.testing.assert_array_equal(ball.half_extents, [0.02, 0.02, 0.02])
    rot = np.zeros(9)
    mujoco.mju_axisAngle2Quat(q := np.zeros(4), np.array([1.0, 1.0, 0.0]) / math.sqrt(2), 0.7)
    mujoco.mju_quat2Mat(rot, q)
    np.testing.assert_allclose(ball.widths(rot.reshape(3, 3)), [0.04, 0.04, 0.04], atol=1e-15)


def test_mesh_support_is_its_farthest_vertex_and_its_digest_hashes_the_vertices():
    mesh = Mesh((0.01,), TETRA)
    np.testing.assert_array_equal(mesh.support((0.0, 0.0, 1.0)), TETRA[3])
    np.testing.assert_array_equal(mesh.support((-1.0, -1.0, 0.0)), TETRA[2])
    np.testing.assert_array_equal(mesh.half_extents, [0.01, 0.01, 0.015])
    assert mesh.geometry_digest() == hashlib.sha1(np.ascontiguousarray(TETRA, float)).hexdigest()
    assert Box((0.01, 0.01, 0.01)).geometry_digest() is None and Sphere((0.01,)).geometry_digest() is None


def test_widths_of_a_turned_box_swap_its_extents():
    rot_z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(Box((0.01, 0.02, 0.03)).widths(rot_z90), [0.04, 0.02, 0.06])
    np.testing.assert_allclose(Cylinder((0.02, 0.015)).widths(np.eye(3)), [0.04, 0.04, 0.03])


def test_the_catalog_grasp_widths_are_those_of_before_the_shapes():
    from tsigl.tasks.grasps import catalog_grasp_widths

    # the old code sampled a cylinder's rim at 64 points: within 0.02 mm of the exact widths
    lo, hi = catalog_grasp_widths()
    np.testing.assert_allclose(lo * 1e3, [37.0, 22.5, 17.0], atol=0.02)
    np.testing.assert_allclose(hi * 1e3, [76.0, 44.0, 40.0], atol=0.02)


def test_scaling_scales_every_length_of_the_shape():
    assert Box((0.01, 0.02, 0.03)).scaled(2.0).size == (0.02, 0.04, 0.06)
    assert Sphere((0.01,)).scaled(2.0).size == (0.02,)
    np.testing.assert_allclose(Mesh((0.01,), TETRA).scaled(0.5).vertices, TETRA * 0.5)
    ball = ObjectSpec("b", "sphere", (0.01,), 0.03).scaled(1.5)
    assert (ball.kind, ball.size, ball.shape.size) == ("sphere", (0.015,), (0.015,))


# ---- one-line errors ----------------------------------------------------------------------------------
KINDS = "valid kinds: box, cylinder, mesh, sphere"


@pytest.mark.parametrize("args,message", [
    (("t", "torus", (0.01,), 0.03), f"object 't': unknown kind 'torus'; {KINDS}"),
    (("b", "sphere", (0.01, 0.02), 0.03), "object 'b': a sphere has 1 size ([radius]), got (0.01, 0.02)"),
    (("b", "box", (0.01, 0.02), 0.03), "object 'b': a box has 3 sizes (half extents [x, y, z]), got (0.01, 0.02)"),
    (("b", "sphere", (-0.01,), 0.03), "object 'b': sizes must be positive, got (-0.01,)"),
    (("m", "mesh", (0.01,), 0.03), "object 'm': a mesh needs (V>=4, 3) vertices"),
], ids=["unknown kind", "sphere size count", "box size count", "negative radius", "mesh without vertices"])
def test_a_bad_object_spec_raises_one_line(args, message):
    with pytest.raises(ValueError) as e:
        ObjectSpec(*args)
    assert str(e.value) == message


def test_a_box_given_vertices_is_refused():
    with pytest.raises(ValueError, match=r"^object 'b': vertices are for kind mesh, not box$"):
        ObjectSpec("b", "box", (0.01, 0.01, 0.01), 0.03, vertices=TETRA)


BALL = {"kind": "sphere", "size": [0.02], "mass": 0.04, "friction": 1.0}


@pytest.mark.parametrize("content,message", [
    ({**BALL, "kind": "torus"}, f"unknown kind 'torus'; {KINDS}"),
    ({**BALL, "kind": ["sphere"]}, f"unknown kind ['sphere']; {KINDS}"),
    ({**BALL, "size": [0.02, 0.01]}, "size of a sphere is 1 number, [radius] in m; got [0.02, 0.01]"),
    ({k: v for k, v in BALL.items() if k != "size"}, "missing size (sphere: [radius], m)"),
    ({**BALL, "vertices": TETRA.tolist()}, "vertices is for kind mesh, not sphere"),
    ({"kind": "mesh", "size": [0.01], "vertices": TETRA.tolist(), "mass": 0.03, "friction": 1.0},
     "size is for kind box, cylinder, sphere, not mesh"),
    ({**BALL, "size": [0.05]}, "too large for the hand's grasp workspace"),
], ids=["unknown kind", "kind not a string", "size count", "missing size", "vertices", "mesh with size", "too large"])
def test_a_bad_sphere_file_raises_one_line(tmp_path, content, message):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(content))
    with pytest.raises(ValueError) as e:
        load_object_file(p)
    assert str(e.value).startswith(f"object 'bad' ({p}): {message}") and "\n" not in str(e.value)


def test_the_registry_refuses_a_taken_kind_and_lists_the_file_fields_as_before():
    with pytest.raises(ValueError, match="shape kind must be a new non-empty name, got 'box'"):
        register_shape(type("Box2", (Shape,), {"kind": "box"}))
    assert sorted(SHAPES) == ["box", "cylinder", "mesh", "sphere"]
    assert OBJECT_FILE_FIELDS == ("name", "kind", "size", "vertices", "file", "scale", "mass", "friction")


# ---- the sphere kind, end to end up to the scene ------------------------------------------------------
def test_the_ball_file_loads_and_builds_a_sphere_geom_of_its_radius():
    from tsigl.tasks.grasps import GRASP_CENTRE, surface_distance

    ball = get_object(object_file_id(EXAMPLES / "ball.json"))
    assert (ball.name, ball.kind, ball.size, ball.mass, ball.friction) == ("ball", "sphere", (0.02,), 0.04, 1.0)
    assert isinstance(ball.shape, Sphere)
    model = build_scene(ball, pos=GRASP_CENTRE)
    for name in (C.OBJECT_GEOM, "goal:marker"):
        g = model.geom(name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and g.size[0] == 0.02, name
    assert model.geom(C.OBJECT_GEOM).contype[0] != 0 and model.geom("goal:marker").contype[0] == 0
    # the grasp generator's ray cast finds the surface at the radius in every direction
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for a in (90.0, 213.0, 327.0, 268.0):
        u = np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
        assert surface_distance(model, data, GRASP_CENTRE, u) == pytest.approx(0.02, abs=1e-9)


@pytest.mark.parametrize("kind,size,verts", [("box", (0.017, 0.014, 0.012), None), ("cylinder", (0.02, 0.015), None),
                                             ("sphere", (0.018,), None), ("mesh", (0.016,), BRICK)])
def test_every_kind_builds_its_geom_and_the_ray_cast_meets_its_support_along_x(kind, size, verts):
    from tsigl.tasks.grasps import GRASP_CENTRE, surface_distance

    model = build_scene(ObjectSpec("o", kind, size, 0.03, vertices=verts), pos=GRASP_CENTRE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    shape = make_shape(kind, size, verts)
    # along +x the ray meets the surface as far out as the support point reaches
    assert surface_distance(model, data, GRASP_CENTRE, np.array([1.0, 0.0, 0.0])) == pytest.approx(
        shape.support((1.0, 0.0, 0.0))[0], abs=1e-6)


# ---- the grasp cache keys of the existing kinds -------------------------------------------------------
#: grasp_file of catalog objects and object files, computed on the code before the shape classes: every
#: shipped grasp file under tsigl/data/grasps and every user's cache is found under these names (grasp
#: version 1, the layout of that time)
PINNED_KEYS = {
    ("cube", ("th", "ff", "mf")): "cube-th-ff-mf-0ea8bc3e88.npz",
    ("cylinder", ("th", "ff", "mf")): "cylinder-th-ff-mf-ef5ab8acc1.npz",
    ("cone", ("th", "ff", "mf")): "cone-th-ff-mf-c47754e791.npz",
    ("tuna_can", ("th", "ff", "mf", "rf")): "tuna_can-th-ff-mf-rf-281a6ba769.npz",
    ("spam_can", ("th", "ff", "mf", "rf")): "spam_can-th-ff-mf-rf-ac4dab6c9c.npz",
    ("mustard_bottle", ("th", "ff", "mf")): "mustard_bottle-th-ff-mf-8426288f3a.npz",
    ("small_box.json", ("th", "ff", "mf")): "small_box-th-ff-mf-c92e9c80a7.npz",
    ("hex_prism.json", ("th", "ff", "mf", "rf")): "hex_prism-th-ff-mf-rf-a948b56dd9.npz",
}


@pytest.mark.parametrize("name,fingers", list(PINNED_KEYS), ids=[f"{n}-{len(f)}" for n, f in PINNED_KEYS])
def test_the_grasp_cache_keys_of_box_cylinder_and_mesh_objects_are_unchanged(name, fingers):
    from tsigl.tasks.grasps import grasp_file

    ident = object_file_id(EXAMPLES / name) if name.endswith(".json") else name
    assert grasp_file(ident, fingers, version=1) == PINNED_KEYS[name, fingers]


def test_a_cylinder_files_grasp_cache_key_is_unchanged(tmp_path):
    from tsigl.tasks.grasps import grasp_file

    p = tmp_path / "can.json"
    p.write_text(json.dumps({"name": "can", "kind": "cylinder", "size": [0.02, 0.015], "mass": 0.05, "friction": 1.2}))
    assert grasp_file(str(p), version=1) == "can-th-ff-mf-72300a3a48.npz"
