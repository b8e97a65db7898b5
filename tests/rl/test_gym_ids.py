"""``import tsigl`` registers the gymnasium ids cheaply, and ``gymnasium.make`` builds the env from them."""

import subprocess
import sys
import textwrap


def _python(code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter: the registry and sys.modules start empty, as in a user's script."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)


def test_import_tsigl_registers_the_ids_without_loading_mujoco_or_torch():
    res = _python("""
        import sys
        import tsigl
        import gymnasium as gym
        gym.register_envs(tsigl)
        ids = sorted(i for i in gym.registry if i.startswith("tsigl/"))
        heavy = sorted(m for m in ("mujoco", "torch", "rsl_rl", "matplotlib", "tsigl.tasks", "tsigl.sim")
                       if m in sys.modules)
        print(ids, heavy)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ("['tsigl/LeapSkill2Reposition-v0', 'tsigl/Skill2Reposition-v0', "
                                  "'tsigl/Skill3Reorient-v0', 'tsigl/Skill3ReorientEasy-v0'] []")


def test_gym_make_works_after_import_tsigl():
    res = _python("""
        import gymnasium as gym, tsigl
        env = gym.make("tsigl/Skill2Reposition-v0")
        obs, info = env.reset(seed=0)
        obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs.shape == env.observation_space.shape == obs2.shape, (obs.shape, env.observation_space)
        env.close()
        print("ok", env.unwrapped.task.config.skill)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "reposition"]


def test_gym_make_of_the_leap_hand_builds_its_task():
    res = _python("""
        import gymnasium as gym, tsigl
        env = gym.make("tsigl/LeapSkill2Reposition-v0")
        obs, info = env.reset(seed=0)
        obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
        task = env.unwrapped.task
        assert obs.shape == obs2.shape == env.observation_space.shape
        # the LEAP hand's 16 motors, each at its 0.2196 N·m limit
        limits = sorted({float(v) for v in task.sim.models[0].actuator_ctrlrange[:, 1].round(4)})
        print(task.config.hand, task.config.skill, task.sim.models[0].nu, limits)
        env.close()
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["leap", "reposition", "16", "[0.2196]"]


def test_every_hand_id_names_a_shipped_hand_and_a_task_its_grasps_fit():
    from tsigl.gym_ids import HAND_GYM_IDS
    from tsigl.hand.hands import HANDS
    from tsigl.tasks.registry import task_config

    assert HAND_GYM_IDS
    for gid, (task, hand) in HAND_GYM_IDS.items():
        cfg = task_config(task, hand=hand)
        layouts = HANDS[hand].grasp_layouts[cfg.grasp_version]
        assert cfg.fingers in layouts.finger_angles, gid
        assert gid == f"tsigl/{hand.capitalize()}{''.join(w.capitalize() for w in task.split('-'))}-v0"
