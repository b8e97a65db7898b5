"""Skill 3's task revision 2: goals that ask for 3 δ of motion, and the first revision still there for old runs."""

from __future__ import annotations

import json

import pytest

from tsigl.rl.train import check_same_task, trained_task_settings
from tsigl.tasks.config import TaskConfig
from tsigl.tasks.goal_stats import goal_statistics
from tsigl.tasks.grasp_screen import screen_file
from tsigl.tasks.registry import task_config
from tsigl.tasks.skills import (REVISION_1_FIELDS, SKILL2_REPOSITION, SKILL3_REORIENT, SKILL3_REORIENT_EASY,
                                preset_of_version)

FOUR = ("th", "ff", "mf", "rf")


def test_skill3s_goals_lie_three_tolerances_apart_and_revision_1s_did_not():
    now = goal_statistics(SKILL3_REORIENT, draws=20_000)
    before = goal_statistics(preset_of_version(SKILL3_REORIENT, 2, revision=1), draws=20_000)
    assert SKILL3_REORIENT.task_revision == 2 and SKILL3_REORIENT.k_upper == 25.0
    assert now["median_step"] >= 3 * now["delta"] == pytest.approx(0.3)
    assert before["median_step"] < 2 * before["delta"]  # 0.153 rad, 1.5 delta
    assert now["inside_delta_at_draw"] < before["inside_delta_at_draw"]


def test_revision_1_is_the_first_presets_settings_and_the_simplified_skill_keeps_them():
    r1 = preset_of_version(SKILL3_REORIENT, 2, revision=1)
    assert (r1.task_revision, r1.goals.goal_rot_max, r1.filter.k_max, r1.k_upper) == (1, 0.22, None, 10.0)
    # everything else is the preset's
    assert r1 == TaskConfig(**{**SKILL3_REORIENT.flat_dict(), **REVISION_1_FIELDS["reorient"]})
    easy = SKILL3_REORIENT_EASY
    assert (easy.task_revision, easy.goals.goal_rot_max, easy.k_upper) == (1, 0.22, 10.0)
    assert preset_of_version(SKILL3_REORIENT, 2) is SKILL3_REORIENT
    # grasp version 1 had one revision, with its own goals
    v1 = preset_of_version(SKILL3_REORIENT, 1)
    assert (v1.grasp_version, v1.task_revision, v1.goals.goal_rot_max, v1.k_upper) == (1, 1, 0.12, 10.0)


def test_a_revision_a_preset_never_had_is_a_one_line_error():
    with pytest.raises(ValueError, match="no task revision 2"):
        preset_of_version(SKILL2_REPOSITION, 2, revision=2)
    with pytest.raises(ValueError, match="only task revision 1"):
        preset_of_version(SKILL3_REORIENT, 1, revision=2)
    with pytest.raises(ValueError, match="unknown task_revision 3"):
        task_config("skill3-reorient", task_revision=3)
    with pytest.raises(ValueError, match="unknown task_revision"):
        task_config("skill3-reorient", task_revision=True)


def test_revision_1s_screens_keep_their_names_and_revision_2_has_its_own():
    # revision 1's pool is the one shipped before revision 2 existed, which its runs recorded
    assert screen_file("cube", FOUR, revision=1) == "screen-cube-th-ff-mf-rf-bb308688c2-c00e425331.json"
    assert screen_file("cube", FOUR) == screen_file("cube", FOUR, revision=2) != screen_file("cube", FOUR, revision=1)


def _old_run_config() -> dict:
    """A skill-3 run of revision 1 as its config.json recorded it: before task_revision existed."""
    old = preset_of_version(SKILL3_REORIENT, 2, revision=1).to_dict()
    old.pop("task_revision")
    return {"task": "skill3-reorient", "method": "tsigl", "task_config": json.loads(json.dumps(old, default=list))}


def test_an_old_skill3_run_evaluates_on_its_own_task_and_resumes_with_its_values():
    old = _old_run_config()
    assert trained_task_settings(old, "skill3-reorient", "tsigl") == {"goal_rot_max": 0.22, "k_max": None,
                                                                      "task_revision": 1}
    with pytest.raises(ValueError, match="goal_rot_max 0.22 -> 0.44.*k_max None -> 25.0.*task_revision 1 -> 2"):
        check_same_task(old, task_config("skill3-reorient", method="tsigl"), "cannot resume R")
    check_same_task(old, task_config("skill3-reorient", method="tsigl", goal_rot_max=0.22, k_max=None,
                                     task_revision=1), "cannot resume R")
