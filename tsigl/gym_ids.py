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
#: gymnasium id -> (tsigl task name, hand) for the tasks of the other shipped hands (``tsigl.hand.hands.HANDS``).
#: The LEAP hand has skill 2 only: its three-finger grasps hold every catalog object, its four-finger ones
#: do not (``docs/findings/leap-hand.md``).
HAND_GYM_IDS: dict[str, tuple[str, str]] = {
    "tsigl/LeapSkill2Reposition-v0": ("skill2-reposition", "leap"),
}


def register() -> None:
    """Register every id of :data:`GYM_IDS` and :data:`HAND_GYM_IDS` with gymnasium (idempotent); needs
    gymnasium."""
    from gymnasium.envs.registration import register as gym_register, registry

    ids = {gid: {"task": name} for gid, name in GYM_IDS.items()}
    ids |= {gid: {"task": name, "hand": hand} for gid, (name, hand) in HAND_GYM_IDS.items()}
    for gid, kwargs in ids.items():
        if gid not in registry:
            gym_register(id=gid, entry_point="tsigl.rl.gym_env:TsiglEnv", kwargs=kwargs,
                         vector_entry_point="tsigl.rl.gym_env:TsiglVectorEnv")
