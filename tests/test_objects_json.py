"""Objects from a JSON file: loading each kind, one-line errors (function and CLI), the grasp cache key,
identifiers in configs and other processes, and one short stress run on an example object."""

import functools
import json
import math
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tsigl.cli import app
from tsigl.objects import (
    convex_hull_volume,
    get_object,
    load_object_file,
    object_file_id,
    resolve_objects,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "objects"


# a fresh grasp cache: the grasps here are generated, as on a user's first run
pytestmark = pytest.mark.usefixtures("fresh_grasp_cache")


def _write(tmp_path: Path, obj, name: str = "obj.json") -> Path:
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


BOX = {"kind": "box", "size": [0.017, 0.014, 0.012], "mass": 0.035, "friction": 0.8}


# ---- loading ------------------------------------------------------------------------------------------
def test_a_box_and_a_cylinder_load_with_their_sizes(tmp_path):
    box = load_object_file(_write(tmp_path, {**BOX, "name": "my_box"}))
    assert (box.name, box.kind, box.size, box.mass, box.friction) == ("my_box", "box", (0.017, 0.014, 0.012),
                                                                      0.035, 0.8)
    np.testing.assert_allclose(box.half_extents, [0.017, 0.014, 0.012])
    cyl = load_object_file(_write(tmp_path, {"kind": "cylinder", "size": [0.02, 0.015], "mass": 0.05,
                                             "friction": 1.2}, "can.json"))
    assert (cyl.name, cyl.kind, cyl.size, cyl.mass, cyl.friction) == ("can", "cylinder", (0.02, 0.015), 0.05, 1.2)
    np.testing.assert_allclose(cyl.half_extents, [0.02, 0.02, 0.015])  # the name defaults to the file's stem


def test_a_mesh_from_vertices_is_centred_on_its_volume_centroid(tmp_path):
    # a wedge: right triangle legs 30 mm (x) and 24 mm (y), extruded 20 mm along z, given off-centre.
    # Volume 1/2 * 30 * 24 * 20 mm^3 = 7200 mm^3; centroid (10, 8, 10) mm from the right-angle corner.
    tri = [[0, 0], [0.03, 0], [0, 0.024]]
    verts = [[x + 0.1, y, z] for z in (0.0, 0.02) for x, y in tri]
    obj = load_object_file(_write(tmp_path, {"kind": "mesh", "vertices": verts, "mass": 0.02, "friction": 1.0},
                                  "wedge.json"))
    assert obj.kind == "mesh" and obj.vertices.shape == (6, 3)
    np.testing.assert_allclose(obj.vertices[0], [-0.010, -0.008, -0.010], atol=1e-7)
    np.testing.assert_allclose(obj.half_extents, [0.020, 0.016, 0.010], atol=1e-7)
    np.testing.assert_allclose(convex_hull_volume(obj.vertices)[1], 7.2e-6, rtol=1e-5)


def test_the_example_obj_and_a_binary_stl_load_as_meshes(tmp_path):
    # hex_prism.obj: circumradius 19 mm, 30 mm long, in mm (scale 0.001): volume 3 sqrt(3) / 2 R^2 L
    hexp = get_object(str(EXAMPLES / "hex_prism.json"))
    assert (hexp.name, hexp.kind, hexp.mass, hexp.friction) == ("hex_prism", "mesh", 0.045, 0.9)
    np.testing.assert_allclose(hexp.half_extents, [0.019, 0.019 * math.sqrt(3) / 2, 0.015], rtol=1e-5)
    np.testing.assert_allclose(convex_hull_volume(hexp.vertices)[1], 1.5 * math.sqrt(3) * 0.019**2 * 0.030,
                               rtol=1e-5)
    # a 36 x 28 x 24 mm box as a binary STL, its corner at the origin: 12 triangles
    h = np.array([0.036, 0.028, 0.024])
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * h
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
             (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    with open(tmp_path / "brick.stl", "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for t in faces:
            f.write(struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *corners[v]) for v in t) + b"\0\0")
    brick = load_object_file(_write(tmp_path, {"kind": "mesh", "file": "brick.stl", "mass": 0.04, "friction": 1.0},
                                    "brick.json"))
    np.testing.assert_allclose(brick.half_extents, h / 2, atol=1e-6)
    np.testing.assert_allclose(convex_hull_volume(brick.vertices)[1], np.prod(h), rtol=1e-4)


def test_identifiers_are_absolute_paths_that_load_in_any_process(tmp_path, monkeypatch):
    _write(tmp_path, BOX, "b.json")
    monkeypatch.chdir(tmp_path)
    ident = object_file_id("b.json")
    assert resolve_objects("cube, b.json") == ("cube", ident) and Path(ident).is_absolute()
    from tsigl.tasks.config import TaskConfig

    cfg = TaskConfig(objects=("b.json",))
    assert cfg.object_names == (ident,)
    # another process, another working directory: the identifier alone finds the object
    out = subprocess.run([sys.executable, "-c", f"from tsigl.objects import get_object; print(get_object({ident!r}).size)"],
                         cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(0.017, 0.014, 0.012)"


# ---- bad input: one line naming the problem -------------------------------------------------------------
BAD = [
    ("malformed JSON", '{"kind": "box",', "malformed JSON"),
    ("not an object", "[1, 2]", "expected a JSON object"),
    ("unknown kind", {**BOX, "kind": "torus"}, "unknown kind 'torus'; valid kinds: box, cylinder, mesh, sphere"),
    ("unknown field", {**BOX, "frictoin": 1.0}, "unknown field(s) frictoin"),
    ("missing size", {k: v for k, v in BOX.items() if k != "size"}, "missing size (box: half extents"),
    ("size count", {**BOX, "size": [0.01, 0.01]}, "size of a box is 3 numbers"),
    ("negative size", {**BOX, "size": [0.017, -0.014, 0.012]}, "size must be positive and finite"),
    ("NaN size", '{"kind": "box", "size": [0.017, NaN, 0.012], "mass": 0.03, "friction": 1}',
     "size must be positive and finite"),
    ("missing mass", {k: v for k, v in BOX.items() if k != "mass"}, "missing mass"),
    ("negative mass", {**BOX, "mass": -0.03}, "mass must be a positive finite number, got -0.03"),
    ("NaN mass", '{"kind": "box", "size": [0.017, 0.014, 0.012], "mass": NaN, "friction": 1}',
     "mass must be a positive finite number, got nan"),
    ("missing friction", {k: v for k, v in BOX.items() if k != "friction"}, "missing friction"),
    ("zero friction", {**BOX, "friction": 0}, "friction must be a positive finite number, got 0"),
    ("string friction", {**BOX, "friction": "high"}, "friction must be a positive finite number, got 'high'"),
    ("catalog name", {**BOX, "name": "cube"}, "name 'cube' is taken by the catalog"),
    ("too few vertices", {"kind": "mesh", "vertices": [[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0]], "mass": 0.03,
                          "friction": 1}, "a mesh needs at least 4 vertices"),
    ("coplanar vertices", {"kind": "mesh", "vertices": [[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0], [0.02, 0.02, 0]],
                           "mass": 0.03, "friction": 1}, "degenerate mesh: mesh 'm' has coplanar vertices"),
    ("flat vertices", {"kind": "mesh", "vertices": [[0, 0, 0], [0.03, 0, 0], [0, 0.03, 0], [0.03, 0.03, 1e-8]],
                       "mass": 0.03, "friction": 1}, "degenerate mesh: its vertices are (nearly) coplanar"),
    ("bad vertices", {"kind": "mesh", "vertices": [[0, 0], [1, 1]], "mass": 0.03, "friction": 1},
     "vertices must be a list of [x, y, z] points"),
    ("vertices and file", {"kind": "mesh", "vertices": [[0, 0, 0]], "file": "x.obj", "mass": 0.03, "friction": 1},
     "a mesh needs either vertices"),
    ("missing mesh file", {"kind": "mesh", "file": "nowhere.obj", "mass": 0.03, "friction": 1},
     "mesh file '"),
    ("too large", {**BOX, "size": [17, 14, 12]}, "too large for the hand's grasp workspace: its width across the "
                                                 "fingers (x) is 34000 mm; the hand grasps objects of width"),
    ("too small", {**BOX, "size": [0.017, 0.001, 0.012]}, "too small for the hand's grasp workspace: its width "
                                                         "between thumb and fingers (y) is 2 mm"),
]


@pytest.mark.parametrize("content,message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_object_files_raise_one_line_naming_the_problem(tmp_path, content, message):
    p = _write(tmp_path, content, "bad.json")
    with pytest.raises((ValueError, FileNotFoundError)) as e:
        resolve_objects(f"cube,{p}")
    assert message in str(e.value) and "\n" not in str(e.value)


STRESS = ["stress", "--task", "skill2-reposition", "--method", "tsigl-safe", "--policy", "kmax", "--envs", "4",
          "--steps", "20", "--seed", "1", "--threads", "1", "--json", "--no-progress"]


def test_the_cli_reports_each_bad_file_in_one_line(tmp_path, tsigl_cli):
    missing = str(tmp_path / "missing.json")
    cases = [(str(_write(tmp_path, c, f"bad{i}.json")), m) for i, (_, c, m) in enumerate(BAD)]
    cases.append((missing, f"object file {missing!r} not found"))
    commands = (["eval", "--policy", "ftodg", "--task", "skill2-reposition"], STRESS,
                ["render", "--policy", "ftodg", "--task", "skill2-reposition", "--out", str(tmp_path / "x.mp4")])
    for i, (path, message) in enumerate(cases):
        # every case through eval; a few through stress and render too (the same loader, a slower start)
        for cmd in commands if i in (0, 2, len(cases) - 1) else commands[:1]:
            flag = "--object" if cmd[0] == "render" else "--objects"
            code, out, err = tsigl_cli(*cmd, flag, path)
            assert code == 2 and out == "", (cmd[0], path, out)
            assert err.startswith("error: ") and message in err and err.count("\n") == 1, (cmd[0], err)
    # typer's runner (no main()): a failed command, the error's message one line
    res = CliRunner().invoke(app, ["train", "--objects", cases[2][0], "--out", str(tmp_path / "run")])
    assert res.exit_code != 0 and "unknown kind 'torus'" in str(res.exception) and "\n" not in str(res.exception)
    assert not (tmp_path / "run").exists()
    code, _, err = tsigl_cli("experiment", "grasp-force", "--objects", str(EXAMPLES / "small_box.json"), "--dry-run")
    assert code == 2 and "tsigl experiment takes catalog objects only" in err


def test_an_object_the_hand_cannot_grasp_says_so_with_sizes_that_work(tmp_path):
    from tsigl.tasks.grasps import GraspConfig, make_grasps

    # 16 mm across the fingers is inside the three-finger workspace, too narrow for four fingers
    p = _write(tmp_path, {**BOX, "size": [0.008, 0.015, 0.015], "name": "narrow"}, "narrow.json")
    with pytest.raises(ValueError) as e:
        make_grasps(str(p), GraspConfig(fingers=("th", "ff", "mf", "rf"), count=1))
    msg = str(e.value)
    assert msg.startswith(f"object 'narrow' ({p}): the hand cannot grasp it: no stable grasp found with fingers "
                          "th, ff, mf, rf; the catalog's objects, which it grasps, are ")
    assert re.search(r"\d+-\d+ mm between thumb and fingers \(y\), \d+-\d+ mm across the fingers \(x\), "
                     r"\d+-\d+ mm along the palm normal \(z\)", msg) and "\n" not in msg


# ---- grasp cache --------------------------------------------------------------------------------------
def test_the_grasp_cache_key_follows_the_content_not_the_path(tmp_path):
    from tsigl.tasks.grasps import grasp_file

    p = _write(tmp_path, BOX, "b.json")
    key = grasp_file(str(p))
    assert key.startswith("b-th-ff-mf-") and key != grasp_file("cube")
    for change in ({"mass": 0.036}, {"friction": 0.7}, {"size": [0.017, 0.014, 0.013]}, {"name": "other"}):
        _write(tmp_path, {**BOX, **change}, "b.json")
        assert grasp_file(str(p)) != key, change
    _write(tmp_path, json.dumps(BOX, indent=4), "b.json")  # layout only: the same object, the same grasps
    assert grasp_file(str(p)) == key
    (tmp_path / "moved").mkdir()
    assert grasp_file(str(_write(tmp_path / "moved", BOX, "b.json"))) == key
    # a mesh file's vertices are part of the key too
    shutil.copy(EXAMPLES / "hex_prism.obj", tmp_path / "hex_prism.obj")
    hexp = _write(tmp_path, (EXAMPLES / "hex_prism.json").read_text(), "hex.json")
    before = grasp_file(str(hexp))
    obj = tmp_path / "hex_prism.obj"
    obj.write_text(obj.read_text().replace("v 19.0000 0.0000 -15.0", "v 19.5000 0.0000 -15.0"))
    assert grasp_file(str(hexp)) != before


# ---- end to end ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_stress_runs_on_an_example_object_and_a_run_trained_on_it_resumes(tmp_path, monkeypatch, tsigl_cli):
    from tsigl.tasks import grasps

    path = "examples/objects/small_box.json"
    monkeypatch.chdir(ROOT)
    # 2 grasps kept (6 candidates) instead of 8 (24): the same generation, a quarter of its ~11 s
    monkeypatch.setattr(grasps, "GraspConfig", functools.partial(grasps.GraspConfig, count=2))
    # every cached grasp (no screen): the screen of an object file is tested in tests/tasks/test_grasp_screen.py,
    # and here it would cost a minute of the suite
    code, out, err = tsigl_cli(*STRESS, "--objects", f"cube,{path}", "--set", "grasp_screen=false")
    assert code == 0, err
    res = json.loads(out)
    ident = str(ROOT / path)
    assert list(res["objects"]) == ["cube", ident]
    box = res["objects"][ident]
    assert box["env_steps"] == 80 and box["drops"] >= 0 and 0 <= box["goals_reached"] <= box["goals_ended"]

    from tsigl.rl.train import PPOConfig, train

    kw = dict(envs=4, steps=32, seed=0, out=tmp_path / "run", progress=False, threads=1,
              ppo=PPOConfig(hidden_dims=(8, 8), save_interval=1), objects=resolve_objects(path))
    train("skill2-reposition", max_iterations=1, **kw)
    stored = json.loads((tmp_path / "run" / "config.json").read_text())
    assert stored["task_config"]["objects"] == [ident] and list(stored["grasp_files"]) == [ident]
    assert train("skill2-reposition", resume=True, **kw)["iteration"] == 1
