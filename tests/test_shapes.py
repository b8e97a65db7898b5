"""Object kinds as shape classes: each shape's geometry against hand-computed values, the one-line error
of an unknown kind, and the grasp cache keys of the existing kinds pinned to their values from before the
shape classes."""

import hashlib
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tsigl.objects import OBJECT_FILE_FIELDS, ObjectSpec, build_scene, object_file_id
from tsigl.shapes import SHAPES, Box, Cylinder, Mesh, Shape, make_shape, register_shape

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


def test_mesh_support_is_its_farthest_vertex_and_its_digest_hashes_the_vertices():
    mesh = Mesh((0.01,), TETRA)
    np.testing.assert_array_equal(mesh.support((0.0, 0.0, 1.0)), TETRA[3])
    np.testing.assert_array_equal(mesh.support((-1.0, -1.0, 0.0)), TETRA[2])
    np.testing.assert_array_equal(mesh.half_extents, [0.01, 0.01, 0.015])
    assert mesh.geometry_digest() == hashlib.sha1(np.ascontiguousarray(TETRA, float)).hexdigest()
    assert Box((0.01, 0.01, 0.01)).geometry_digest() is None and Cylinder((0.01, 0.01)).geometry_digest() is None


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
    np.testing.assert_allclose(Mesh((0.01,), TETRA).scaled(0.5).vertices, TETRA * 0.5)
    box = ObjectSpec("b", "box", (0.01, 0.02, 0.03), 0.03).scaled(1.5)
    assert (box.kind, box.shape.size) == ("box", box.size) and box.size == pytest.approx((0.015, 0.03, 0.045))


# ---- one-line errors ----------------------------------------------------------------------------------
KINDS = "valid kinds: box, cylinder, mesh"


@pytest.mark.parametrize("args,message", [
    (("t", "torus", (0.01,), 0.03), f"object 't': unknown kind 'torus'; {KINDS}"),
    (("b", "box", (0.01, 0.02), 0.03), "object 'b': a box has 3 sizes (half extents [x, y, z]), got (0.01, 0.02)"),
    (("b", "cylinder", (-0.01, 0.01), 0.03), "object 'b': sizes must be positive, got (-0.01, 0.01)"),
    (("m", "mesh", (0.01,), 0.03), "object 'm': a mesh needs (V>=4, 3) vertices"),
], ids=["unknown kind", "box size count", "negative radius", "mesh without vertices"])
def test_a_bad_object_spec_raises_one_line(args, message):
    with pytest.raises(ValueError) as e:
        ObjectSpec(*args)
    assert str(e.value) == message


def test_a_box_given_vertices_is_refused():
    with pytest.raises(ValueError, match=r"^object 'b': vertices are for kind mesh, not box$"):
        ObjectSpec("b", "box", (0.01, 0.01, 0.01), 0.03, vertices=TETRA)


def test_the_registry_refuses_a_taken_kind_and_lists_the_file_fields_as_before():
    with pytest.raises(ValueError, match="shape kind must be a new non-empty name, got 'box'"):
        register_shape(type("Box2", (Shape,), {"kind": "box"}))
    assert sorted(SHAPES) == ["box", "cylinder", "mesh"]
    assert OBJECT_FILE_FIELDS == ("name", "kind", "size", "vertices", "file", "scale", "mass", "friction")


@pytest.mark.parametrize("kind,size,verts", [("box", (0.017, 0.014, 0.012), None), ("cylinder", (0.02, 0.015), None),
                                             ("mesh", (0.016,), BRICK)])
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
#: shipped grasp file under tsigl/data/grasps and every user's cache is found under these names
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
    assert grasp_file(ident, fingers) == PINNED_KEYS[name, fingers]


def test_a_cylinder_files_grasp_cache_key_is_unchanged(tmp_path):
    from tsigl.tasks.grasps import grasp_file

    p = tmp_path / "can.json"
    p.write_text(json.dumps({"name": "can", "kind": "cylinder", "size": [0.02, 0.015], "mass": 0.05, "friction": 1.2}))
    assert grasp_file(str(p)) == "can-th-ff-mf-72300a3a48.npz"
