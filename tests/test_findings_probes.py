"""The probe scripts beside the findings (docs/findings/): the gain-rate bound of gain_rate_probe.py, the windows of
joint_limit_base_rate.py."""

from __future__ import annotations

import numpy as np
import pytest
from tests.scripts import load_script

from tsigl.tasks import base
from tsigl.tasks.registry import make_task


def test_gain_rate_bound_clips_k_rl_about_the_applied_gains_and_is_undone():
    probe = load_script("docs/findings/gain_rate_probe.py")
    task = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1, k_max=8000.0)
    task.reset()
    task.K[:] = 3000.0
    up = np.ones((2, task.num_actions))  # +1: K_max = 8000 unbounded
    with probe.gain_rate_bound(500.0):
        np.testing.assert_allclose(task.gains_from_actions(up), 3500.0)
        np.testing.assert_allclose(task.gains_from_actions(-up), 2500.0)  # -1 would be 0
        np.testing.assert_allclose(task.gains_from_actions(0 * up), 3500.0)  # 4000, 1000 above K
    np.testing.assert_allclose(task.gains_from_actions(up), 8000.0)  # the task's own mapping is back
    assert base.Task.gains_from_actions.__name__ == "gains_from_actions"
    with probe.gain_rate_bound(0.0):
        np.testing.assert_allclose(task.gains_from_actions(-up), 0.0)  # 0: off
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="rate"):
            with probe.gain_rate_bound(bad):
                pass
    task.close()


def test_joint_limit_windows_stay_inside_episodes_and_split_drops_from_the_rest():
    probe = load_script("docs/findings/joint_limit_base_rate.py")
    # 5 control steps, 2 envs, 2 joints, windows of 2 steps. Env 0 ends an episode at step 1 (a time-out)
    # and drops at step 4; env 1 drops at step 2.
    at = np.zeros((5, 2, 2), bool)
    at[:, 0, 0] = [1, 1, 0, 1, 1]  # env 0, joint 0
    at[:, 1, 1] = [0, 1, 1, 0, 0]  # env 1, joint 1
    drop = np.zeros((5, 2), bool)
    drop[4, 0] = drop[2, 1] = True
    done = drop.copy()
    done[1, 0] = True
    first, stand, anywhere, is_drop = probe.windows(at, drop, done, 2)
    # by window end t, env 0 before env 1: t=1 env 1; t=2 env 1 (its drop); t=3 env 0 (steps 2-3, after the
    # time-out); t=4 env 0 (its drop) and env 1 (steps 3-4, its new episode). Left out: env 0 at 1 (ends in
    # a time-out) and 2 (spans it), env 1 at 3 (spans its drop's reset).
    assert is_drop.tolist() == [False, True, False, True, False]
    assert first[:, 0].tolist() == [False, False, False, True, False]
    assert stand[:, 0].tolist() == [False, False, False, True, False]
    assert first[:, 1].tolist() == [False, True, False, False, False]
    assert stand[:, 1].tolist() == [False, True, False, False, False]
    assert anywhere[:, 0].tolist() == [False, False, True, True, False]  # t=3: step 3 only
    assert anywhere[:, 1].tolist() == [True, True, False, False, False]


def test_action_saturation_reads_the_beta_std_in_action_units():
    """Var of Beta(a, b) is ab / ((a + b)^2 (a + b + 1)); on [-1, 1] the std doubles. Raw outputs 0 give
    a = b = softplus(0) + 1 = 1 + ln 2."""
    import torch
    from rsl_rl.modules.distribution import BetaDistribution

    probe = load_script("docs/findings/action_saturation.py")

    class Policy:  # the three attributes of rsl_rl's MLPModel the helper uses
        distribution = BetaDistribution(2)

        @staticmethod
        def get_latent(obs):
            return obs

        @staticmethod
        def mlp(latent):
            return latent

    raw = torch.zeros(3, 2, 2)
    raw[1, 0, 1] = 2.0  # env 1, action 1: alpha = softplus(2) + 1
    std = probe._beta_std(Policy, raw)
    a0 = 1.0 + np.log(2.0)
    a1 = 1.0 + np.log1p(np.exp(2.0))

    def beta_std(a, b):
        return 2.0 * np.sqrt(a * b / ((a + b) ** 2 * (a + b + 1.0)))

    assert std.shape == (3, 2)
    np.testing.assert_allclose(std[0], beta_std(a0, a0), rtol=1e-6)
    np.testing.assert_allclose(std[1, 1], beta_std(a1, a0), rtol=1e-6)
    assert std[1, 1] < std[1, 0]  # a sharper Beta


def test_base_rate_probe_flags_clipped_torques_per_control_step():
    """A limit of ~0 clips every commanded torque of every step; a huge one none; joint-limit flags are the
    joint positions within the forensics' tolerance of a limit, read after the step."""
    from tsigl.experiments.forensics import LIMIT_TOL
    from tsigl.hand import constants as C

    probe = load_script("docs/findings/joint_limit_base_rate.py")
    names = [j for f in ("th", "ff", "mf") for j in C.FINGER_JOINTS[f]]
    cols = np.array([C.HAND_JOINTS.index(j) for j in names])
    out = {}
    for label, limit in (("tiny", 1e-12), ("huge", 1e9)):
        task = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1)
        task.sim.torque_limit = np.full_like(task.sim.torque_limit, limit)
        flags = probe.attach(task, cols, "torque-saturation")
        task.reset()
        for _ in range(3):
            task.step(np.zeros((2, task.num_actions)))
        out[label] = np.array(flags)
        task.close()
    assert out["tiny"].shape == (3, 2, len(cols))
    assert out["tiny"].mean() > 0.9 and not out["huge"].any()
    task = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1)
    flags = probe.attach(task, cols, "joint-limit")
    task.reset()
    task.step(np.zeros((2, task.num_actions)))
    q = task.sim.qpos[:, task.sim.hand_qpos_adr[cols]]
    lo, hi = task.sim.jnt_range[cols, 0], task.sim.jnt_range[cols, 1]
    np.testing.assert_array_equal(flags[0], (q - lo < LIMIT_TOL) | (hi - q < LIMIT_TOL))
    task.close()


def test_the_leap_hand_s_table_is_the_one_its_shipped_evaluations_give():
    tables = load_script("docs/findings/leap_tables.py")
    shipped = (tables.ROOT / "reference-results" / "leap" / "fixed-gains.md").read_text()
    assert tables.table() == shipped
    assert "| fixed K_max (action 1) | 0.500 | 0.451 | 0.718 | 0.698 | 0.592 | 0 |" in shipped
