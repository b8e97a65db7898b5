"""The paper's skills as :class:`TaskConfig` presets (SPEC §5); the mechanism is shared (:class:`Task`).

| name | fingers | RL gains | sensing | δ | T |
|---|---|---|---|---|---|
| skill1-grasp | th, ff, mf | none (1 dummy action, ignored) | joints | 5 mm on X_VF drift | 4 s |
| skill2-reposition | th, ff, mf | P_i, 9 | joints (sensorless VF) | 2.5 mm | 4 s |
| skill3-reorient | th, ff, mf, rf | O_n,i, O_t,i, 24 | + object orientation | 0.1 rad | 4 s |
| skill3-reorient-easy | as skill 3 | 24 | as skill 3 | 0.4 rad | 5 s |

Goals (our choice, unpublished): skill 2 draws X_d = X_VF at reset + U(±8 mm, ±8 mm, ±4 mm) (x, y in the
VF plane, z along the palm normal); skill 3 draws R_d = Rot(a, θ) R_obj at reset with a uniform random
axis a and θ ~ U(0, 0.3 rad); skill 1's goal is X_VF at reset (hold still).
"""

from __future__ import annotations

from tsigl.tasks.base import Task, TaskConfig

SKILL1_GRASP = TaskConfig(skill="grasp", fingers=("th", "ff", "mf"), delta=0.005, goal_time=4.0)
SKILL2_REPOSITION = TaskConfig(skill="reposition", fingers=("th", "ff", "mf"), delta=0.0025, goal_time=4.0)
SKILL3_REORIENT = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.1, goal_time=4.0)
SKILL3_REORIENT_EASY = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), delta=0.4, goal_time=5.0)


def make_skill_task(config: TaskConfig, autoreset: bool = True) -> Task:
    """Factory shared by every skill: the skill differs only in its config."""
    return Task(config, autoreset=autoreset)
