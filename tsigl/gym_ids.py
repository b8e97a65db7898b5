"""The gymnasium ids of tsigl's tasks, registered by ``import tsigl`` where gymnasium is installed.

Registration uses string entry points (``"tsigl.rl.gym_env:TsiglEnv"``), so it imports gymnasium's
registry only: MuJoCo, the hand model and the task code load when ``gymnasium.make`` first builds an env.
"""

from __future__ import annotations

#: gymnasium id -> tsigl task name (``tsigl.tasks.registry``)
GYM_IDS: dict[str, str] = {
    "tsigl/Skill2Reposition-v0": "skill2-reposition",
    "tsigl/Skill3Reorient-v0": "skill3-reorient",
    "tsigl/Skill3ReorientEasy-v0": "skill3-reorient-easy",
}


def register() -> None:
    """Register every id of :data:`GYM_IDS` with gymnasium (idempotent); needs gymnasium."""
    from gymnasium.envs.registration import register as gym_register, registry

    for gid, name in GYM_IDS.items():
        if gid not in registry:
            gym_register(id=gid, entry_point="tsigl.rl.gym_env:TsiglEnv", kwargs={"task": name},
                         vector_entry_point="tsigl.rl.gym_env:TsiglVectorEnv")
