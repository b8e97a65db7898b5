"""Videos (tsigl.viz.render): MP4 length and size, goal marker, force arrows, bad input, the CLI command."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import tsigl.rl.train as train_mod
from tsigl.rotations import quat_to_mat
from tsigl.tasks.registry import make_task
from tsigl.viz import render as R

TINY = {"seconds": 0.5, "fps": 20, "width": 64, "height": 48, "progress": False}


def read_frames(path) -> list[np.ndarray]:
    with imageio.get_reader(str(path), format="FFMPEG") as reader:
        return [np.asarray(f) for f in reader]


@pytest.fixture()
def task():
    t = make_task("skill2-reposition", n_envs=1, objects=("tuna_can",), threads=1, seed=1000)
    t.reset()
    t.step(np.zeros((1, t.num_actions)))
    # evaluate FTODG at the current state, so controller.last and the readouts describe the same instant
    t.controller(t.sim)
    yield t
    t.close()


def test_ftodg_clip_has_requested_length_and_size(tmp_path):
    res = R.render(tmp_path / "clip.mp4", policy="ftodg", task="skill2-reposition", object_name="tuna_can", **TINY)
    assert res == {"path": str(tmp_path / "clip.mp4"), "frames": 10, "width": 64, "height": 48, "fps": 20,
                   "seconds": 0.5, "task": "skill2-reposition", "policy": "ftodg", "object": "tuna_can"}
    frames = read_frames(tmp_path / "clip.mp4")
    assert len(frames) == round(0.5 * 20)
    assert all(f.shape == (48, 64, 3) for f in frames)
    with imageio.get_reader(str(tmp_path / "clip.mp4"), format="FFMPEG") as reader:
        assert reader.get_meta_data()["fps"] == 20
    # not a blank video: the hand and the object are in view
    assert frames[0].std() > 10


def test_trained_run_clip_is_deterministic_and_uses_the_policy(tmp_path, tiny_run, monkeypatch):
    calls = []
    real = train_mod.load_policy

    def spy(run_dir, env, checkpoint=None):
        pol = real(run_dir, env, checkpoint)

        def counted(obs):
            a = pol(obs)
            calls.append(a.clone())
            return a

        return counted

    monkeypatch.setattr(train_mod, "load_policy", spy)
    kw = {**TINY, "seconds": 0.3, "fps": 10, "forces": True}
    res = R.render(tmp_path / "a.mp4", run=tiny_run, object_name="tuna_can", **kw)
    assert res["policy"] == "trained" and res["task"] == "skill2-reposition" and res["frames"] == 3
    # 3 frames at 0, 0.1, 0.2 s; the frame at 0.2 s is taken inside the 5th 50 ms control step
    assert len(calls) == 5 and calls[0].shape == (1, 9)
    first = calls[:]
    calls.clear()
    R.render(tmp_path / "b.mp4", run=tiny_run, object_name="tuna_can", **kw)
    assert all(np.array_equal(x.numpy(), y.numpy()) for x, y in zip(first, calls))
    a, b = read_frames(tmp_path / "a.mp4"), read_frames(tmp_path / "b.mp4")
    assert len(a) == len(b) == 3 and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_goal_marker_is_translucent_at_the_goal_and_visible(task):
    task.x_d[0] += [0.012, 0.0, 0.004]  # a goal far enough from the object to see the copy beside it
    scene = R.Scene(task, 160, 120)
    img = scene.frame()
    m, d = scene.model, scene.data
    assert len(scene.goal_geoms) == 1 and m.geom_rgba[scene.goal_geoms[0], 3] < 1
    assert m.geom_rgba[scene.goal_geoms[0], 3] == pytest.approx(R.GOAL_RGBA[3])
    r = task.sim.readout(task.fingers)
    x_vf = r.tips[0].mean(0)  # equal f_d on every finger: X_VF is the tip centroid
    expected = r.obj_pos[0] + task.x_d[0] - x_vf
    np.testing.assert_allclose(d.mocap_pos[scene.mocap_id], expected, atol=1e-12)
    np.testing.assert_allclose(d.geom_xpos[scene.goal_geoms[0]], expected, atol=1e-9)  # kinematics ran
    np.testing.assert_allclose(d.mocap_quat[scene.mocap_id], r.obj_quat[0], atol=1e-12)
    # the physics model is untouched: the colour edit lives in the render-only copy
    assert task.sim.models[0].geom_rgba[scene.goal_geoms[0], 3] != pytest.approx(R.GOAL_RGBA[3])
    plain = R.Scene(task, 160, 120, goal=False).frame()
    changed = np.abs(img.astype(int) - plain.astype(int)).sum(-1) > 30
    assert changed.sum() > 50
    # the changed pixels lie around the object's image, the middle of the frame (the camera looks at it)
    rows, cols = np.nonzero(changed)
    assert 20 < rows.mean() < 100 and 30 < cols.mean() < 130
    scene.close()


def test_reorientation_goal_copy_has_the_goal_orientation():
    t = make_task("skill3-reorient-easy", n_envs=1, objects=("spam_can",), threads=1, seed=3)
    t.reset()
    scene = R.Scene(t, 64, 48)
    pos, quat = scene.goal_pose()
    r = t.sim.readout(t.fingers)
    np.testing.assert_allclose(pos, r.obj_pos[0])
    np.testing.assert_allclose(quat_to_mat(quat), t.R_d[0], atol=1e-9)
    assert np.linalg.norm(t.R_d[0] - r.obj_rot[0]) > 1e-3  # the goal is a real rotation away
    scene.close()
    t.close()


def test_force_overlay_adds_one_arrow_per_finger_along_the_commanded_forces(task):
    plain = R.Scene(task, 96, 72)
    plain_img = plain.frame()
    arrows = R.Scene(task, 96, 72, forces=True)
    img = arrows.frame()
    n0, n1 = plain.renderer.scene.ngeom, arrows.renderer.scene.ngeom
    assert n1 - n0 == task.F == 3
    f = R.tip_forces(task)[0]
    # the commanded tip forces are what FTODG turns into torques: u = Jᵀ f − C q̇
    state = task.controller.hand_state()
    C = task.config.ftodg.damping_array[:, None] * state.joint_mask
    u = np.einsum("fkj,fk->fj", state.J[0], f) - C * state.qd[0]
    np.testing.assert_allclose(u, task.controller.last.u[0], atol=1e-10)
    assert np.all(np.linalg.norm(f, axis=1) > 1.0)  # a grasp squeezes with newtons on every finger
    tips = task.sim.readout(task.fingers).tips[0]
    for k in range(task.F):
        g = arrows.renderer.scene.geoms[n0 + k]
        assert g.type == mujoco.mjtGeom.mjGEOM_ARROW
        np.testing.assert_allclose(g.pos, tips[k], atol=1e-6)
        z = np.asarray(g.mat).reshape(3, 3)[:, 2]
        np.testing.assert_allclose(z, f[k] / np.linalg.norm(f[k]), atol=1e-5)
        drawn = g.size[2] * R.ARROW_DRAWN_FRACTION
        assert drawn == pytest.approx(R.FORCE_SCALE * np.linalg.norm(f[k]), rel=1e-5)

    # the arrows are pasted over the frame: their colour shows up although they point into the object
    def arrow_pixels(im):
        r, g, b = (im[..., c].astype(int) for c in range(3))
        return (r > 150) & (g < 90) & (b > 150)

    assert arrow_pixels(plain_img).sum() == 0
    depth_tested = arrows.renderer.render()  # the scene alone, arrows hidden inside the object and fingers
    assert arrow_pixels(img).sum() > 30
    assert arrow_pixels(img).sum() > 2 * arrow_pixels(depth_tested).sum()
    plain.close()
    arrows.close()


def test_arrow_is_drawn_from_start_to_end():
    """add_arrow compensates MuJoCo's arrow mesh (it covers half of size[2]); measured in pixels."""
    m = mujoco.MjModel.from_xml_string("<mujoco><visual><headlight ambient='1 1 1'/></visual></mujoco>")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 0.3, 90.0, -90.0  # top-down, world x to the right
    spans = []
    with mujoco.Renderer(m, 240, 320) as r:
        for kind in ("arrow", "cylinder"):
            r.update_scene(d, cam)
            start, end = np.array([-0.05, 0.0, 0.0]), np.array([0.05, 0.0, 0.0])
            if kind == "arrow":
                R.add_arrow(r.scene, start, end, 0.002, (0, 1, 0, 1))
            else:
                g = R.add_geom(r.scene)
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CYLINDER, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                    np.array([0, 1, 0, 1], np.float32))
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.002, start, end)
            cols = np.flatnonzero((r.render()[:, :, 1] > 100).any(0))
            spans.append((cols.min(), cols.max()))
    (a0, a1), (c0, c1) = spans
    assert c1 - c0 > 80  # the reference cylinder covers the 10 cm from start to end
    # the cone's apex thins below a pixel: allow a few pixels there (half length would miss by ~50)
    assert abs(a0 - c0) <= 2 and abs(a1 - c1) <= 6


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"run": "no/such/run"}, FileNotFoundError, "no trained run at 'no/such/run'"),
    ({"policy": "ftodg", "task": "skill2-reposition", "object_name": "teapot"}, ValueError, "unknown object 'teapot'"),
    ({"policy": "ftodg", "task": "skill9"}, ValueError, "unknown task 'skill9'"),
    ({"policy": "random", "task": "skill2-reposition"}, ValueError, "unknown policy 'random'"),
    ({"policy": "ftodg", "task": None}, ValueError, "needs a task name"),
    ({"policy": "trained", "task": "skill2-reposition"}, ValueError, "needs a run folder"),
    ({"policy": "ftodg", "task": "skill2-reposition", "object_name": "eval"}, ValueError, "one object name"),
    ({"seconds": 0}, ValueError, "seconds must be > 0"),
    ({"seconds": -1.0}, ValueError, "seconds must be > 0"),
    ({"seconds": float("nan")}, ValueError, "seconds must be > 0"),
    ({"fps": 0}, ValueError, "fps must be > 0"),
    ({"width": 0}, ValueError, "width must be a positive integer"),
    ({"height": -48}, ValueError, "height must be a positive integer"),
    ({"width": 65}, ValueError, "must be even"),
    ({"seconds": 0.01, "fps": 10}, ValueError, "gives no frame"),
])
def test_bad_input_raises_one_line(tmp_path, kwargs, error, message):
    kw = {"policy": "ftodg", "task": "skill2-reposition", **TINY, **kwargs}
    if "run" in kwargs:
        kw.pop("policy")
    with pytest.raises(error) as e:
        R.render(tmp_path / "x.mp4", **kw)
    assert message in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "x.mp4").exists()


def test_bad_run_and_output_raise(tmp_path, tiny_run):
    with pytest.raises(ValueError, match="do not pass a run"):
        R.render(tmp_path / "x.mp4", run=tiny_run, policy="ftodg", **TINY)
    empty = tmp_path / "empty_run"
    empty.mkdir()
    (empty / "config.json").write_text(json.dumps({"task": "skill2-reposition", "method": "tsigl"}))
    with pytest.raises(FileNotFoundError, match=r"no model_\*\.pt checkpoint"):
        R.render(tmp_path / "x.mp4", run=empty, **TINY)
    ftodg = {"policy": "ftodg", "task": "skill2-reposition", **TINY}
    with pytest.raises(ValueError, match="must be an .mp4 file"):
        R.render(tmp_path / "x.avi", **ftodg)
    (tmp_path / "a_file").write_text("")
    with pytest.raises(ValueError, match="cannot create output folder"):
        R.render(tmp_path / "a_file" / "x.mp4", **ftodg)
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        R.render(tmp_path / "dir.mp4", **ftodg)
    if os.geteuid() != 0:  # root writes into read-only folders
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(ValueError, match="is not writable"):
            R.render(ro / "x.mp4", **ftodg)


def test_cli_renders_and_reports_errors_in_one_line(tmp_path, tsigl_cli):
    out = tmp_path / "cli.mp4"
    code, stdout, stderr = tsigl_cli("render", "--policy", "ftodg", "--task", "skill2-reposition",
                                   "--object", "tuna_can", "--seconds", "0.2", "--fps", "10", "--width", "32",
                                   "--height", "24", "--forces", "--out", str(out))
    assert code == 0, stderr
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["frames"] == 2 and (res["width"], res["height"]) == (32, 24) and res["path"] == str(out)
    assert len(read_frames(out)) == 2
    for args, message in [
        (["--run", str(tmp_path / "nope"), "--policy", "ftodg"],
         "policy 'ftodg' runs fixed gains; do not pass a run with it"),
        (["--run", str(tmp_path / "nope")], f"no trained run at '{tmp_path / 'nope'}' (config.json missing)"),
        (["--policy", "ftodg", "--task", "skill2-reposition", "--seconds", "-1"], "seconds must be > 0, got -1.0"),
    ]:
        code, _, stderr = tsigl_cli("render", *args, "--out", str(out))
        assert code == 2 and stderr.strip().splitlines() == [f"error: {message}"]


def test_forces_overlay_is_refused_for_end_to_end_runs(tmp_path):
    """e2e has no FTODG, so there are no commanded tip forces to draw: a clear error, not a traceback."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"task": "skill3-reorient", "method": "e2e"}))
    (run / "model_0.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="has no FTODG"):
        R.render(tmp_path / "c.mp4", run=str(run), object_name="tuna_can", seconds=0.1, forces=True)
