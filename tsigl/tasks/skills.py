"""The paper's skills as :class:`TaskConfig` presets (the paper's §4); the mechanism is shared (:class:`Task`).

| name | fingers | RL gains | sensing | δ | T |
|---|---|---|---|---|---|
| skill1-grasp | th, ff, mf | none (1 dummy action, ignored) | joints | 5 mm on X_VF drift | 4 s |
| skill2-reposition | th, ff, mf | P_i, 9 | joints (sensorless VF) | 2.5 mm | 4 s |
| skill3-reorient | th, ff, mf, rf | O_n,i, O_t,i, 24 | + object orientation | 0.1 rad | 4 s |
| skill3-reorient-easy | as skill 3 | 24 | as skill 3 | 0.4 rad | 5 s |

Goals (our choice, unpublished), on grasp version 2: skill 2 draws X_d = X_VF at reset + U(±9.5 mm) per
axis (x, y in the VF plane, z along the palm normal); skill 3 draws R_d = Rot(a, θ) R_obj at reset with a
random axis a in the x-z plane (the grasps cannot tilt the object about y) and θ ~ U(0, 0.22 rad); skill
1's goal is X_VF at reset (hold still). Grasp version 1's presets (:func:`preset_of_version`) drew
U(±4, ±4, ±2 mm) and θ ~ U(0, 0.12 rad) about a uniform axis.

Both ranges are calibrated the same way: fixed mid-range gains (the paper's FTODG baseline) reach about
94 % of the goals (skill 2: 0.949; skill 3: 0.931), and K_max about 99 % (0.988, 0.993), so learned gains
have room (TaskConfig.goals.goal_pos_range, TaskConfig.goals.goal_rot_max). In skill 2, K_max drops objects (10 in
128 envs × 400 steps) where mid gains drop none: the gains must be chosen.
Skill 3 also lowers the passive joint springs to 0.1 N·m/rad: at 0.25 they resisted tilts of the object
enough to stall FTODG short of δ (TaskConfig.controller.joint_stiffness). With δ = 0.4 rad above the whole goal range,
the simplified skill 3 asks mainly that the object be held within 0.4 rad of each goal for 1.5 s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from tsigl.tasks.base import Task, TaskConfig
from tsigl.tasks.config import VERSION_1_FIELDS
from tsigl.tasks.grasps import GraspSet

SKILL1_GRASP = TaskConfig(skill="grasp", fingers=("th", "ff", "mf"), delta=0.005, goal_time=4.0)
SKILL2_REPOSITION = TaskConfig(skill="reposition", fingers=("th", "ff", "mf"), delta=0.0025, goal_time=4.0)
#: skill 3's calibrated goal range (rad), goal axes and joint springs (N·m/rad); see the module docstring
SKILL3_GOAL_ROT_MAX = 0.22
SKILL3_GOAL_AXES = (1.0, 0.0, 1.0)
SKILL3_JOINT_STIFFNESS = 0.1
SKILL3_REORIENT = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.1, goal_time=4.0,
                             goal_rot_max=SKILL3_GOAL_ROT_MAX, goal_rot_axis_weights=SKILL3_GOAL_AXES,
                             joint_stiffness=SKILL3_JOINT_STIFFNESS)
SKILL3_REORIENT_EASY = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.4, goal_time=5.0,
                                  goal_rot_max=SKILL3_GOAL_ROT_MAX, goal_rot_axis_weights=SKILL3_GOAL_AXES,
                                  joint_stiffness=SKILL3_JOINT_STIFFNESS)


#: What the presets' goal settings were in grasp version 1 (TaskConfig.grasp_version): the ranges calibrated
#: on those grasps, per skill ("all" for every skill: every task config holds the skill-2 range). A preset of
#: version 1 is the task the first reproduction's runs trained on.
VERSION_1_GOALS: dict[str, dict] = {
    "all": {"goal_pos_range": (0.004, 0.004, 0.002),
            **{k: v for k, v in VERSION_1_FIELDS.items() if k != "grasp_version"}},
    "reorient": {"goal_rot_max": 0.12},
}


def preset_of_version(preset: TaskConfig, version: int) -> TaskConfig:
    """``preset`` as it was for grasp ``version``: its grasp version, with version 1's goal settings there."""
    if version == preset.grasp_version:
        return preset
    extra = {**VERSION_1_GOALS["all"], **VERSION_1_GOALS.get(preset.skill, {})} if version == 1 else {}
    return dataclasses.replace(preset, grasp_version=version, **extra)


def make_skill_task(config: TaskConfig, autoreset: bool = True, *,
                    grasps: Mapping[str, GraspSet] | None = None) -> Task:
    """Factory shared by every skill: the skill differs only in its config. ``grasps`` is the task's grasp
    pool (see :class:`~tsigl.tasks.episode.HandEpisodes`; :func:`tsigl.tasks.registry.make_task` resolves it)."""
    return Task(config, autoreset=autoreset, grasps=grasps)
