"""The paper's skills as :class:`TaskConfig` presets (the paper's §4); the mechanism is shared (:class:`Task`).

| name | fingers | RL gains | sensing | δ | T |
|---|---|---|---|---|---|
| skill1-grasp | th, ff, mf | none (1 dummy action, ignored) | joints | 5 mm on X_VF drift | 4 s |
| skill2-reposition | th, ff, mf | P_i, 9 | joints (sensorless VF) | 2.5 mm | 4 s |
| skill3-reorient | th, ff, mf, rf | O_n,i, O_t,i, 24 | + object orientation | 0.1 rad | 4 s |
| skill3-reorient-easy | as skill 3 | 24 | as skill 3 | 0.4 rad | 5 s |

Goals (our choice, unpublished), on grasp version 2: skill 2 draws X_d = X_VF at reset + U(±9.5 mm) per
axis (x, y in the VF plane, z along the palm normal); skill 3 draws R_d = Rot(a, θ) R_obj at reset with a
random axis a in the x-z plane (the grasps cannot tilt the object about y) and θ ~ U(0, 0.44 rad); skill
1's goal is X_VF at reset (hold still). Grasp version 1's presets (:func:`preset_of_version`) drew
U(±4, ±4, ±2 mm) and θ ~ U(0, 0.12 rad) about a uniform axis.

Both ranges are calibrated the same way: fixed mid-range gains (the paper's FTODG baseline) reach about
94 % of the goals on the training objects (skill 2: 0.949; skill 3: 0.950), so learned gains have room
(TaskConfig.goals.goal_pos_range, TaskConfig.goals.goal_rot_max); consecutive goals lie a median of 5.0 δ
(skill 2) and 3.1 δ (skill 3) apart (``tsigl goals``). K_max drops objects where mid gains drop none (skill 2:
10 in 128 envs × 400 steps; skill 3: 5 in 64 × 400): the gains must be chosen.

Skill 3's preset has two revisions on grasp version 2 (:attr:`TaskConfig.task_revision`). Revision 1 drew
θ ~ U(0, 0.22 rad) at the skill's K_max of 10 N for the O gains: mid gains reached 0.931 of its goals, but
consecutive goals lay only 1.5 δ apart, and no lighter grasp let mid gains go further. Revision 2 (the
preset now) raises K_max to 25 N, our choice where the paper gives no bound, and doubles the range to
0.44 rad: mid gains then reach 0.950 (:data:`SKILL3_K_MAX`). :func:`preset_of_version` gives the
earlier revision, which old runs trained on, and the simplified skill 3 keeps.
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
#: skill 3's calibrated goal range (rad), K_max of its O gains (N), goal axes and joint springs (N·m/rad), in
#: the preset's revision 2; see the module docstring. Calibrated on the training objects with fixed-gain FTODG
#: (``tsigl eval --policy ftodg --task skill3-reorient --objects train --envs 16 --max-steps 400
#: --ftodg-action 0 --set goal_rot_max=R --set k_max=K --json``, the mean of the objects'
#: ``goal_success_rate``; reference-results/studies/goals-v2): at R = 0.43 rad mid gains reach 0.885 at
#: K = 20 N, 0.944 at 25, 0.953 at 27.5, 0.962 at 30 and 0.980 at 40, with no drop in any; R = 0.43 puts
#: consecutive goals a median 0.299 rad apart, just short of 3 δ, so the range is 0.44 (0.306 rad), where mid
#: gains reach 0.950 at 25 N and 0.962 at 27.5, and K_max (``--ftodg-action 1``) 0.968 at 25 N with 5 drops.
SKILL3_GOAL_ROT_MAX = 0.44
SKILL3_K_MAX = 25.0
SKILL3_GOAL_AXES = (1.0, 0.0, 1.0)
SKILL3_JOINT_STIFFNESS = 0.1
#: what revision 2 of the skill-3 preset changed, at revision 1's values (TaskConfig.task_revision)
REVISION_1_FIELDS: dict[str, dict] = {"reorient": {"goal_rot_max": 0.22, "k_max": None, "task_revision": 1}}
SKILL3_REORIENT = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.1, goal_time=4.0,
                             goal_rot_max=SKILL3_GOAL_ROT_MAX, goal_rot_axis_weights=SKILL3_GOAL_AXES,
                             joint_stiffness=SKILL3_JOINT_STIFFNESS, k_max=SKILL3_K_MAX, task_revision=2)
#: the simplified skill 3 (never trained so far) keeps revision 1's goals: with δ = 0.4 rad above their whole
#: range it asks that the object be held near each goal, not that it be turned far
SKILL3_REORIENT_EASY = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.4, goal_time=5.0,
                                  goal_rot_axis_weights=SKILL3_GOAL_AXES,
                                  joint_stiffness=SKILL3_JOINT_STIFFNESS, **REVISION_1_FIELDS["reorient"])


#: What the presets' goal settings were in grasp version 1 (TaskConfig.grasp_version): the ranges calibrated
#: on those grasps, per skill ("all" for every skill: every task config holds the skill-2 range). A preset of
#: version 1 is the task the first reproduction's runs trained on.
VERSION_1_GOALS: dict[str, dict] = {
    "all": {"goal_pos_range": (0.004, 0.004, 0.002),
            **{k: v for k, v in VERSION_1_FIELDS.items() if k != "grasp_version"}},
    "reorient": {**REVISION_1_FIELDS["reorient"], "goal_rot_max": 0.12},
}


def preset_of_version(preset: TaskConfig, version: int, revision: int | None = None) -> TaskConfig:
    """``preset`` as it was for grasp ``version`` and, on version 2, its revision ``revision`` (None: the
    preset's own): version 1's goal settings there, revision 1's (:data:`REVISION_1_FIELDS`) for revision 1.
    Version 1 had one revision."""
    if version == 1:
        if revision not in (None, 1):
            raise ValueError(f"grasp version 1 has only task revision 1, not {revision!r}")
        if preset.grasp_version == 1:
            return preset
        return dataclasses.replace(preset, grasp_version=1,
                                   **{**VERSION_1_GOALS["all"], **VERSION_1_GOALS.get(preset.skill, {})})
    cfg = preset if version == preset.grasp_version else dataclasses.replace(preset, grasp_version=version)
    if revision is None or revision == cfg.task_revision:
        return cfg
    if revision != 1 or preset.skill not in REVISION_1_FIELDS:
        raise ValueError(f"the {preset.skill} preset has no task revision {revision!r}; it is revision "
                         f"{cfg.task_revision}" + (", and was revision 1" if preset.skill in REVISION_1_FIELDS else ""))
    return dataclasses.replace(cfg, **REVISION_1_FIELDS[preset.skill])


def make_skill_task(config: TaskConfig, autoreset: bool = True, *,
                    grasps: Mapping[str, GraspSet] | None = None) -> Task:
    """Factory shared by every skill: the skill differs only in its config. ``grasps`` is the task's grasp
    pool (see :class:`~tsigl.tasks.episode.HandEpisodes`; :func:`tsigl.tasks.registry.make_task` resolves it)."""
    return Task(config, autoreset=autoreset, grasps=grasps)
