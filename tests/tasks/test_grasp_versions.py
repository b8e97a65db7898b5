"""Grasp versions: the first layout's files keep their names and its runs resume as they were; the new
layout is a task setting with its own files; the goal box can sit off the reset pose."""

from __future__ import annotations

import json
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from tsigl.hand import constants as C
from tsigl.objects import build_scene
from tsigl.rl.train import task_settings_diff, trained_task_settings
from tsigl.tasks.config import GRASP_VERSION, TaskConfig
from tsigl.tasks.goals import RepositionGoal
from tsigl.tasks.grasp_screen import screen_file
from tsigl.tasks.grasps import LAYOUTS, SEED_POSTURE, grasp_file, solve_ik, surface_distance
from tsigl.tasks.skills import SKILL2_REPOSITION, VERSION_1_GOALS, preset_of_version

THREE = ("th", "ff", "mf")
FOUR = ("th", "ff", "mf", "rf")


def test_version_1_files_keep_the_names_they_were_shipped_under():
    assert grasp_file("cube", THREE, version=1) == "cube-th-ff-mf-0ea8bc3e88.npz"
    assert screen_file("cube", THREE, version=1) == "screen-cube-th-ff-mf-0ea8bc3e88-af085d6350.json"
    assert screen_file("mustard_bottle", FOUR, version=1) == "screen-mustard_bottle-th-ff-mf-rf-916f88186c-450772759a.json"
    # and the new version is another file
    assert grasp_file("cube", THREE, version=2) != grasp_file("cube", THREE, version=1)
    assert GRASP_VERSION == max(LAYOUTS)


def _old_run_config(cfg: TaskConfig) -> dict:
    """config.json of a run made before grasp versions: its task settings without the two new fields."""
    d = json.loads(json.dumps(cfg.flat_dict(), default=list))  # flat, as runs recorded their settings then
    d.pop("grasp_version")
    d.pop("goal_pos_offset")
    return {"task": "skill2-reposition", "task_config": d}


def test_a_run_that_recorded_no_grasp_version_is_a_version_1_run():
    v1 = preset_of_version(SKILL2_REPOSITION, 1)
    assert v1.grasp_version == 1 and v1.goals.goal_pos_range == VERSION_1_GOALS["all"]["goal_pos_range"]
    old = _old_run_config(v1)
    assert task_settings_diff(old, v1) == []  # it resumes on the version-1 task
    diff = task_settings_diff(old, SKILL2_REPOSITION)
    assert "grasp_version 1 -> 2" in diff
    # its evaluation runs the task it learnt: version 1 and that version's goals
    settings = trained_task_settings(old, "skill2-reposition", "tsigl")
    assert settings["grasp_version"] == 1
    if SKILL2_REPOSITION.goals.goal_pos_range != v1.goals.goal_pos_range:
        assert tuple(settings["goal_pos_range"]) == v1.goals.goal_pos_range
    # resuming it on the new task is refused with the error the demo catches
    from tsigl.rl.train import OtherTaskError, check_same_task

    with pytest.raises(OtherTaskError, match="grasp_version 1 -> 2"):
        check_same_task(old, SKILL2_REPOSITION, "run")


def test_an_old_skill3_run_is_evaluated_on_uniform_goal_axes():
    """A skill-3 run of before recorded no axis weights: its goals were about a uniform axis, which its
    evaluation keeps, though the version-2 preset turns about the x-z plane only."""
    from tsigl.tasks.skills import SKILL3_REORIENT

    v1 = preset_of_version(SKILL3_REORIENT, 1)
    assert v1.goals.goal_rot_axis_weights == (1.0, 1.0, 1.0) and v1.goals.goal_rot_max == 0.12
    old = _old_run_config(v1)
    old["task"] = "skill3-reorient"
    old["task_config"].pop("goal_rot_axis_weights")
    assert task_settings_diff(old, v1) == []
    settings = trained_task_settings(old, "skill3-reorient", "tsigl")
    assert tuple(settings["goal_rot_axis_weights"]) == (1.0, 1.0, 1.0) and settings["grasp_version"] == 1


@pytest.mark.parametrize("bad", [0, 3, True, "2"])
def test_an_unknown_grasp_version_is_an_error_naming_the_valid_ones(bad):
    with pytest.raises(ValueError, match=r"unknown grasp_version .*; valid: 1, 2"):
        TaskConfig(grasp_version=bad)


def test_a_bad_grasp_version_on_the_command_line_is_one_line(tsigl_cli):
    code, _, err = tsigl_cli("goals", "--task", "skill2-reposition", "--set", "grasp_version=7")
    assert code == 2 and "unknown grasp_version 7" in err and "Traceback" not in err


@pytest.mark.parametrize("bad", [(0.0, float("nan"), 0.0), (0.0, 0.0)])
def test_a_bad_goal_offset_is_an_error(bad):
    with pytest.raises(ValueError, match="goal_pos_offset"):
        TaskConfig(goal_pos_offset=bad)


def test_the_goal_box_is_centred_at_the_offset():
    cfg = TaskConfig(goal_pos_range=(0.002, 0.004, 0.006), goal_pos_offset=(0.001, -0.003, 0.002))
    n = 200_000
    anchor = np.tile([0.9, 0.8, 0.2], (n, 1))
    stub = SimpleNamespace(config=cfg, rng=np.random.default_rng(0), x_d=np.zeros((n, 3)), anchor_pos=anchor,
                           goal_size=np.zeros(n))
    RepositionGoal().sample(stub, np.arange(n))
    rel = stub.x_d - anchor
    # uniform on offset ± range: the mean is the offset (SE ~ range/sqrt(3n) < 1e-5) and the bounds are exact
    assert np.allclose(rel.mean(0), cfg.goals.goal_pos_offset, atol=5e-5)
    assert np.allclose(rel.min(0), np.subtract(cfg.goals.goal_pos_offset, cfg.goals.goal_pos_range), atol=1e-6)
    assert np.allclose(rel.max(0), np.add(cfg.goals.goal_pos_offset, cfg.goals.goal_pos_range), atol=1e-6)
    # the shape of the draw (the goal size) is the offset-free one, as before offsets existed
    assert stub.goal_size.max() <= 1.0 and stub.goal_size.min() >= 0.0


def _pre_shape(mid_range: float):
    layout = LAYOUTS[2]
    centre = layout.centre(THREE)
    from tsigl.objects import get_object

    model = build_scene(get_object("cube"), pos=centre)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    targets = {}
    for f, a in layout.angles("cube", THREE).items():
        u = np.array([np.cos(np.radians(a)), np.sin(np.radians(a)), 0.0])
        targets[f] = centre + u * (surface_distance(model, data, centre, u) + 0.0105)
    err = solve_ik(model, data, targets, {f: SEED_POSTURE[f] for f in THREE}, mid_range=mid_range)
    margins = []
    for f in THREE:
        for j in C.FINGER_JOINTS[f]:
            jj = model.joint(C.PREFIX + j)
            lo, hi = jj.range
            q = data.qpos[jj.qposadr[0]]
            margins.append(min(q - lo, hi - q) / (hi - lo))
    return err, np.array(margins)


def test_the_pre_shapes_pull_to_mid_range_keeps_the_tips_on_target_and_moves_off_the_limits():
    err0, m0 = _pre_shape(0.0)
    err1, m1 = _pre_shape(0.2)
    assert err0 < 1e-4 and err1 < 1e-4  # the null space leaves the tips where the targets are
    # the redundant joints move towards mid-range (a joint the target itself fixes, FFJ2 here, cannot)
    assert np.mean(m1) > np.mean(m0) + 0.02 and m1.min() > m0.min() - 0.01


def test_contact_tangents_is_the_tangent_of_the_angle_to_the_vf():
    from tsigl.experiments.workspace import contact_tangents

    tips = np.array([[[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0]]])
    vf = np.zeros((1, 3))
    a = np.radians(30.0)
    normals = np.array([[[-np.cos(a), np.sin(a), 0.0], [1.0, 0.0, 0.0]]])
    c = SimpleNamespace(normal=normals, touching=np.array([[True, True]]))
    assert np.allclose(contact_tangents(vf, tips, c), [[np.tan(a), 0.0]], atol=1e-9)
    c = SimpleNamespace(normal=normals, touching=np.array([[True, False]]))
    t = contact_tangents(vf, tips, c)
    assert np.isclose(t[0, 0], np.tan(a)) and np.isnan(t[0, 1])


def test_goal_axis_weights_leave_an_axis_out_and_keep_the_angles():
    from tsigl.rotations import mat_to_quat
    from tsigl.tasks.goals import ReorientGoal

    n = 50_000

    def draw(weights):
        cfg = TaskConfig(skill="reorient", fingers=FOUR, delta=0.1, goal_rot_max=0.4, goal_rot_axis_weights=weights)
        stub = SimpleNamespace(config=cfg, rng=np.random.default_rng(1), n=n, R_d=np.zeros((n, 3, 3)),
                               x_d=np.zeros((n, 3)), anchor_rot=np.tile(np.eye(3), (n, 1, 1)),
                               anchor_pos=np.zeros((n, 3)), goal_size=np.zeros(n))
        ReorientGoal().sample(stub, np.arange(n))
        q = mat_to_quat(stub.R_d)
        angle = 2 * np.arccos(np.clip(np.abs(q[:, 0]), 0, 1))
        axis = q[:, 1:] / np.maximum(np.linalg.norm(q[:, 1:], axis=1, keepdims=True), 1e-12)
        return angle, axis

    angle, axis = draw((1.0, 0.0, 1.0))
    assert np.abs(axis[:, 1]).max() < 1e-9  # no rotation about y
    assert np.abs(axis[:, 0]).mean() == pytest.approx(np.abs(axis[:, 2]).mean(), rel=0.02)  # x and z alike
    # the angle is U(0, 0.4) whatever the axes
    assert angle.max() <= 0.4 + 1e-9 and np.median(angle) == pytest.approx(0.2, abs=0.005)
    _, uniform = draw((1.0, 1.0, 1.0))
    assert np.abs(uniform[:, 1]).mean() == pytest.approx(0.5, abs=0.01)  # |a_y| of a uniform axis: mean 1/2
    for bad in ((0.0, 0.0, 0.0), (1.0, -1.0, 1.0), (1.0, 1.0)):
        with pytest.raises(ValueError, match="goal_rot_axis_weights"):
            TaskConfig(goal_rot_axis_weights=bad)
