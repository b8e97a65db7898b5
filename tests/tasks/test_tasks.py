"""Skill tasks: registry, config validation, env contract, success/drop logic and the CBF in the loop."""

import dataclasses

import numpy as np
import pytest

from tsigl.tasks.base import SuccessTracker, TaskConfig
from tsigl.tasks.registry import REGISTRY, make_task, task_config

N = 4


def _make(name, **kw):
    return make_task(name, n_envs=N, threads=2, **kw)


def test_registry_errors():
    with pytest.raises(ValueError, match="skill2-reposition"):
        make_task("nope")
    with pytest.raises(ValueError, match="unknown task setting.*bogus; valid settings: .*filter.k_max"):
        task_config("skill2-reposition", bogus=1)
    with pytest.raises(ValueError, match="valid methods: tsigl"):
        task_config("skill2-reposition", method="soft9")
    with pytest.raises(ValueError, match="integer multiple"):
        TaskConfig(control_dt=0.005, physics_dt=0.002)
    with pytest.raises(ValueError, match="skill"):
        TaskConfig(skill="fly")
    with pytest.raises(dataclasses.FrozenInstanceError):
        TaskConfig().goals.delta = 1.0


def test_skill_presets():
    assert task_config("skill2-reposition").goals.delta == 0.0025
    assert task_config("skill3-reorient").goals.delta == 0.1 and task_config("skill3-reorient").goals.goal_time == 4.0
    easy = task_config("skill3-reorient-easy")
    assert easy.goals.delta == 0.4 and easy.goals.goal_time == 5.0 and easy.fingers == ("th", "ff", "mf", "rf")
    assert task_config("skill2-reposition").num_actions == 9
    assert task_config("skill3-reorient").num_actions == 24
    assert task_config("skill2-reposition").substeps == 25  # 50 ms control period of 2 ms steps


def test_every_env_simulates_the_configured_step_and_noslip():
    for dt, noslip in ((0.0025, 0), (0.002, 10)):
        task = _make("skill2-reposition", seed=0, physics_dt=dt, noslip_iterations=noslip)
        assert task.config.substeps == round(0.05 / dt)
        assert {(m.opt.timestep, m.opt.noslip_iterations) for m in task.sim.models} == {(dt, noslip)}
        task.close()


def _rollout(name, seed, steps=4):
    task = _make(name, seed=seed)
    obs0 = task.reset()
    rng = np.random.default_rng(0)
    out = [obs0]
    for _ in range(steps):
        r = task.step(rng.uniform(-1, 1, (N, task.num_actions)))
        assert r.obs.shape == (N, task.obs_dim) and r.obs.dtype == np.float32
        assert r.reward.shape == (N,) and r.terminated.shape == (N,) and r.truncated.shape == (N,)
        assert np.isfinite(r.obs).all() and np.isfinite(r.reward).all()
        assert all(k in r.info for k in ("reward/error", "reward/success", "reward/drop", "reward/maintain"))
        out.append(r.obs)
    task.close()
    return np.stack(out)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_env_contract_and_determinism(name):
    a = _rollout(name, seed=3)
    b = _rollout(name, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[-1], a[0])


def test_success_tracker_exact_hold():
    t = SuccessTracker(1, hold_steps=30, goal_steps=80)  # 1.5 s at 20 Hz, T = 4 s
    got = [t.update(np.array([True]))[0][0] for _ in range(30)]
    assert sum(got) == 1 and got[-1]  # exactly one success, at 1.5 s
    assert t.successes[0] == 1 and t.goal_timer[0] == 0 and t.held[0] == 0
    t2 = SuccessTracker(1, hold_steps=30, goal_steps=80)
    got = [t2.update(np.array([True]))[0][0] for _ in range(28)]  # 1.4 s in tolerance
    got.append(t2.update(np.array([False]))[0][0])  # leaves
    got += [t2.update(np.array([True]))[0][0] for _ in range(5)]
    assert sum(got) == 0 and t2.successes[0] == 0


def test_success_tracker_timeout_restarts_at_success():
    t = SuccessTracker(2, hold_steps=3, goal_steps=5)
    outs = [t.update(np.array([True, False])) for _ in range(5)]
    succ = np.array([o[0] for o in outs])
    tout = np.array([o[1] for o in outs])
    assert succ[:, 0].tolist() == [False, False, True, False, False]
    assert not tout[:, 0].any()  # timer restarted at the success (step 3)
    assert tout[:, 1].tolist() == [False, False, False, False, True]


def test_drop_detected_when_object_teleported():
    task = _make("skill2-reposition", randomize=False)
    task.reset()
    r = task.step(np.zeros((N, 9)))
    assert not r.info["drop"].any()
    q, v = task.sim.get_state()
    adr = task.sim.obj_qpos_adr
    q[1, adr:adr + 3] += [0.0, 0.0, 0.3]
    task.sim.set_state([1], q[[1]], v[[1]])
    r = task.step(np.zeros((N, 9)))
    assert r.info["drop"].tolist() == [False, True, False, False]
    assert r.terminated[1] and not r.truncated[1]
    assert task.drops_total == 1
    task.close()


def test_cbf_bounds_huge_gains_in_the_loop():
    f_min, f_max = 5.0, 14.0
    task = _make("skill2-reposition", f_min=f_min, f_max=f_max, randomize=False, action_noise_std=0.0,
                 action_filter=1.0, action_latency_max=0)
    task.reset()
    ones = np.ones((N, 9))
    k_rl = task.gains_from_actions(ones)
    assert np.all(k_rl == 2000.0)
    state, terms = task._terms()
    res = task.cbf(k_rl, state, terms)
    p_before = np.einsum("nfg,nfg->nf", res.a, k_rl) + res.b
    p_after = np.einsum("nfg,nfg->nf", res.a, res.K) + res.b
    assert (p_before > f_max + 1e-6).any()  # the huge gains would leave the band
    eps = res.eps[:, None]
    assert np.all(p_after <= f_max + eps + 1e-6) and np.all(p_after >= f_min - eps - 1e-6)
    r = task.step(ones)
    assert r.info["cbf_changed"].any()
    np.testing.assert_allclose(task.K, res.K)  # the filtered gains are what FTODG runs
    assert task.controller.P is task.K
    task.close()


@pytest.mark.parametrize("name", ["skill3-reorient-easy", "skill2-reposition"])
def test_goal_size_is_the_ended_goals_fraction_of_the_range(name):
    """info["goal_size"] reports the goal that just ended (before a new one is drawn), as a fraction of the
    goal range: angle / goal_rot_max for reorientation, max |offset_k| / range_k for repositioning."""
    from tsigl.tasks.base import rotation_angle

    # every goal is within δ at once and one control step of holding reaches it
    task = _make(name, randomize=False, delta=3.2 if "reorient" in name else 1.0, hold_time=0.05)
    cfg = task.config

    def size_now():
        if cfg.skill == "reorient":
            return rotation_angle(task.R_d, task.anchor_rot) / cfg.goals.goal_rot_max
        return (np.abs(task.x_d - task.anchor_pos) / np.array(cfg.goals.goal_pos_range)).max(1)

    task.reset()
    before = size_now()
    assert np.allclose(task.goal_size, before, atol=1e-9) and 0 < before.min() and before.max() <= 1
    r = task.step(np.zeros((N, task.num_actions)))
    for _ in range(3):
        if r.info["success"].all():
            break
        before = size_now()
        r = task.step(np.zeros((N, task.num_actions)))
    assert r.info["success"].all()
    np.testing.assert_allclose(r.info["goal_size"], before, atol=1e-9)  # the goal that was reached
    np.testing.assert_allclose(task.goal_size, size_now(), atol=1e-9)  # the new goal
    assert not np.allclose(task.goal_size, before)
    task.close()


def test_obs_contacts_appends_the_sensed_contacts():
    """obs_contacts adds ±1 per finger for touching and the unit contact normal, as the sensors read them."""
    kw = dict(seed=2, obs_noise_std=0.0, obs_latency_max=0, action_latency_max=0)
    plain, tactile = _make("skill2-reposition", **kw), _make("skill2-reposition", obs_contacts=True, **kw)
    F = tactile.F
    assert tactile.obs_dim == plain.obs_dim + 4 * F
    for task in (plain, tactile):
        task.reset()
    a = np.zeros((N, plain.num_actions))
    r0, r1 = plain.step(a), tactile.step(a)
    start = plain.obs_dim - plain.num_actions  # the previous gains close the observation, one per action
    np.testing.assert_allclose(r1.obs[:, :start], r0.obs[:, :start], atol=1e-6)
    np.testing.assert_allclose(r1.obs[:, start + 4 * F:], r0.obs[:, start:], atol=1e-6)
    tc = tactile.sim.tip_contacts(tactile.fingers)
    extra = r1.obs[:, start:start + 4 * F]
    touching = extra[:, :F]
    np.testing.assert_array_equal(touching, np.where(tc.touching, 1.0, -1.0))
    assert tc.touching.all()  # a settled grasp touches with every finger
    normals = extra[:, F:].reshape(N, F, 3)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=2), 1.0, atol=1e-5)
    np.testing.assert_allclose(normals, tc.normal, atol=1e-6)
    for task in (plain, tactile):
        task.close()
    with pytest.raises(ValueError, match="obs_contacts must be true or false"):
        TaskConfig(obs_contacts="yes")
    with pytest.raises(ValueError, match="obs_contacts adds to the FTODG tasks"):
        _make("skill3-reorient", method="e2e", obs_contacts=True)
