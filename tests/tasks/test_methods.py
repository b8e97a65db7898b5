"""Training methods (issue #6): tsigl, the soft-constraint baselines and the end-to-end baselines.

Each method trains for 2 iterations; soft1 never calls the CBF filter and tsigl always does; soft2 triples
soft1's r_drop; soft3's γ reaches the rsl_rl runner and survives a resume; the end-to-end action space maps
onto the joint limits, its PD torques saturate at the motor limits, its gravity is what the method says,
and its drops and rewards are those documented.
"""

import dataclasses
import json

import numpy as np
import pytest

import tsigl.rl.train as train_mod
from tsigl.control.cbf import CBFFilter
from tsigl.hand import constants as C
from tsigl.hand.model import HandConfig
from tsigl.jsonio import read_jsonl
from tsigl.rl.evaluate import evaluate
from tsigl.rl.train import METHOD_PPO, PPOConfig, method_ppo, train
from tsigl.rotations import quat_to_mat
from tsigl.tasks.base import (
    E2E_R_DROP,
    END_TO_END_METHODS,
    FRICTION_MU,
    SAFE_CONTACT,
    METHOD_SKILLS,
    METHODS,
    SOFT_BAND_PENALTY,
    SOFT_R_DROP,
    rotation_angle,
    with_method,
)
from tsigl.rotations import mat_to_quat
from tsigl.tasks.e2e import E2EConfig, E2ETask, pd_torques
from tsigl.tasks.methods import method_fields
from tsigl.tasks.config import flatten_settings, setting_names
from tsigl.tasks.registry import make_task, task_config
from tsigl.tasks.skills import SKILL2_REPOSITION

SMALL = PPOConfig(hidden_dims=(32, 32), save_interval=2)
N = 4
QUIET = {"action_noise_std": 0.0, "action_latency_max": 0, "obs_noise_std": 0.0, "obs_latency_max": 0}


def _task(name, method, n=N, **kw):
    kw.setdefault("objects", ("cube",))  # one object: fewer scenes to compile
    return make_task(name, config=task_config(name, method=method, n_envs=n, threads=2, **kw))


def _hold(task):
    """The e2e actions that keep every joint target at the current posture."""
    return task.actions_from_targets(task.sim.qpos[:, task.sim.hand_qpos_adr])


# ---- the method table ---------------------------------------------------------------------------------
def test_method_table_values():
    assert set(METHODS) == {"tsigl", "tsigl-friction", "tsigl-safe", "soft1", "soft2", "soft3", "e2e", "e2e-nograv"}
    assert set(METHOD_SKILLS) == set(METHODS) and set(METHOD_PPO) <= set(METHODS)
    fields = set(setting_names(dotted=False))
    assert all(set(v) <= fields for v in METHODS.values())
    cfgs = {m: task_config("skill2-reposition", method=m) for m in ("tsigl", "soft1", "soft2", "soft3")}
    assert cfgs["tsigl"].filter.use_cbf and cfgs["tsigl"].reward.r_drop == 0.0 and cfgs["tsigl"].reward.band_penalty == 0.0
    for m in ("soft1", "soft2", "soft3"):
        assert not cfgs[m].filter.use_cbf and cfgs[m].reward.band_penalty == SOFT_BAND_PENALTY > 0
    assert cfgs["soft1"].reward.r_drop == SOFT_R_DROP < 0
    assert cfgs["soft2"].reward.r_drop == 3 * cfgs["soft1"].reward.r_drop
    assert cfgs["soft3"].reward.r_drop == cfgs["soft1"].reward.r_drop
    # soft3 = soft1 + a higher discount, a PPO setting
    assert method_ppo("soft1").gamma == PPOConfig().gamma == 0.99
    assert method_ppo("soft3").gamma == 0.995 > method_ppo("soft1").gamma
    assert method_ppo("soft3", SMALL) == dataclasses.replace(SMALL, gamma=0.995)
    # our friction-aware TSIGL: the paper's TSIGL plus the CBF's friction rows, solved by DAQP
    fr = task_config("skill2-reposition", method="tsigl-friction")
    assert fr.filter.use_cbf and fr.reward.r_drop == 0.0 and fr.filter.friction_mu == FRICTION_MU > 0
    assert fr.cbf.friction_mu == FRICTION_MU and fr.cbf.method == "reference" and fr.filter.cbf_rate == "control"
    # ours: the contact rows about the measured normal (DAQP) and the ramped VF target, at the control rate
    safe = task_config("skill2-reposition", method="tsigl-safe")
    assert safe.filter.friction_mu is None and safe.filter.cbf_rate == "control"
    assert cfgs["tsigl"].filter.cbf_rate == "control"
    assert safe.filter.contact_mu == SAFE_CONTACT["contact_mu"]
    assert safe.controller.goal_ramp_speed == SAFE_CONTACT["goal_ramp_speed"] > 0
    assert safe.cbf.method == "reference" and safe.contact_rows.faces == SAFE_CONTACT["contact_faces"]
    others = [task_config("skill2-reposition", method=m) for m in ("tsigl", "tsigl-friction", "soft1")]
    assert all(c.filter.contact_mu is None and c.controller.goal_ramp_speed == 0 for c in others)
    with pytest.raises(ValueError, match="set friction_mu or contact_mu, not both"):
        dataclasses.replace(safe, friction_mu=0.5)
    with pytest.raises(ValueError, match="contact_mu needs use_cbf=True"):
        dataclasses.replace(cfgs["soft1"], contact_mu=0.5)
    with pytest.raises(ValueError, match="faces must be an integer >= 3"):
        dataclasses.replace(safe, contact_faces=2)
    with pytest.raises(ValueError, match="goal_ramp_speed must be >= 0"):
        dataclasses.replace(safe, goal_ramp_speed=-1.0)
    assert cfgs["tsigl"].filter.friction_mu is None and cfgs["tsigl"].cbf.friction_mu is None
    assert all(task_config("skill2-reposition", method=m).filter.friction_mu is None for m in ("soft1", "soft2", "soft3"))
    with pytest.raises(ValueError, match="friction_mu needs use_cbf=True"):
        dataclasses.replace(cfgs["soft1"], friction_mu=0.5)
    e2e = task_config("skill3-reorient", method="e2e")
    assert e2e.num_actions == len(C.HAND_JOINTS) == 22 and not e2e.filter.use_cbf and e2e.reward.r_drop == E2E_R_DROP


def test_unknown_method_and_mismatch_raise():
    cases = [
        (lambda: task_config("skill2-reposition", method="soft9"),
         r"unknown method 'soft9'; valid methods: tsigl, tsigl-friction, tsigl-safe, soft1"),
        (lambda: task_config("skill2-reposition", method="e2e"),
         r"method 'e2e' does not fit task 'skill2-reposition'; valid methods for it: tsigl, tsigl-friction, tsigl-safe, "
         r"soft1, soft2, soft3"),
        (lambda: task_config("skill1-grasp", method="soft1"),
         r"does not fit task 'skill1-grasp'; valid methods for it: tsigl \("),
        (lambda: with_method(SKILL2_REPOSITION, "e2e-nograv"), r"does not fit skill 'reposition'"),
        (lambda: method_ppo("soft4"), r"unknown method 'soft4'"),
        (lambda: E2ETask(task_config("skill3-reorient", n_envs=1)), r"needs an end-to-end method"),
    ]
    for fn, msg in cases:
        with pytest.raises(ValueError, match=msg) as e:
            fn()
        assert "\n" not in str(e.value)


def test_train_rejects_bad_methods_before_writing(tmp_path):
    for task, method, msg in [("skill2-reposition", "e2e", "does not fit task"),
                              ("skill2-reposition", "bogus", "valid methods"),
                              ("skill1-grasp", "tsigl", "has no RL gains to train"),
                              ("skill1-grasp", "e2e-nograv", "fits skill3-reorient, skill3-reorient-easy")]:
        out = tmp_path / f"{task}-{method}"
        with pytest.raises(ValueError, match=msg):
            train(task, method=method, envs=2, steps=16, out=out, ppo=SMALL, progress=False, threads=2)
        assert not out.exists()


# ---- training -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("task,method", [("skill2-reposition", "tsigl"), ("skill2-reposition", "soft1"),
                                         ("skill2-reposition", "tsigl-friction"), ("skill3-reorient", "tsigl-safe"),
                                         ("skill3-reorient", "soft2"), ("skill3-reorient", "e2e"),
                                         ("skill3-reorient-easy", "e2e-nograv")])
def test_method_trains_two_iterations(tmp_path, task, method):
    out = tmp_path / "run"
    r = train(task, method=method, envs=8, steps=32, seed=0, out=out, ppo=SMALL, progress=False, threads=2)
    assert r["iteration"] == 1 and r["iterations"] == 2 and r["env_steps"] == 2 * 16 * 8
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["method"] == method
    for k, v in method_fields(method, task.split("-")[1]).items():  # with the method's per-skill fields
        assert flatten_settings(cfg["task_config"])[k] == v
    assert cfg["ppo"]["gamma"] == 0.99 and cfg["ppo_overrides"] == {}
    lines = read_jsonl(out / "metrics.jsonl")
    assert [m["iteration"] for m in lines] == [0, 1]
    m = lines[-1]
    if method in END_TO_END_METHODS:
        terms = ("reward/dist", "reward/rot", "reward/action", "reward/success", "reward/drop")
        assert m["reward/rot"] > 0 and m["reward/dist"] <= 0 and m["reward/action"] < 0
    else:
        terms = ("reward/error", "reward/maintain", "reward/success", "reward/drop", "reward/band")
    for k in terms:
        assert np.isfinite(m[k])
    if method in ("tsigl", "tsigl-friction", "tsigl-safe"):
        assert m["drops_total"] == 0 and m["reward/drop"] == 0.0 and m["reward/band"] == 0.0
    else:
        assert m["cbf_changed_fraction"] == 0.0 and m["cbf_eps_positive"] == 0
        assert m["reward/drop"] == pytest.approx(cfg["task_config"]["reward"]["r_drop"] * m["drops"] / (16 * 8))
    assert (out / "model_1.pt").exists()
    if method == "e2e":  # evaluate() runs the trained joint-target policy like any other
        res = evaluate(out, "trained", None, "cube", envs=4, max_steps=5, threads=2)
        assert res["method"] == "e2e" and res["objects"]["cube"]["mean_consecutive_successes"] >= 0


def test_soft3_gamma_reaches_runner_and_survives_resume(tmp_path, monkeypatch):
    runners = []
    make_runner = train_mod.make_runner

    def spy(env, ppo):
        runners.append(make_runner(env, ppo))
        return runners[-1]

    monkeypatch.setattr(train_mod, "make_runner", spy)
    out = tmp_path / "soft3"
    # 3 iterations planned, interrupted after 2 (checkpoint model_1), then resumed
    r = train("skill2-reposition", method="soft3", envs=8, steps=48, out=out, ppo=SMALL, progress=False,
              max_iterations=2, threads=2)
    assert r["iteration"] == 1
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["ppo"]["gamma"] == cfg["rsl_rl"]["algorithm"]["gamma"] == 0.995
    assert cfg["ppo_overrides"] == {"gamma": 0.995} and cfg["task_config"]["filter"]["use_cbf"] is False
    assert runners[-1].alg.gamma == 0.995
    r = train("skill2-reposition", method="soft3", envs=8, steps=48, out=out, progress=False, resume=True, threads=2)
    assert r["iteration"] == 2
    assert runners[-1].alg.gamma == 0.995  # the stored PPO settings (SMALL + the override)
    assert runners[-1].alg.get_policy() is not None
    assert json.loads((out / "config.json").read_text())["ppo"] == cfg["ppo"]
    # an explicit PPOConfig on resume must match the run's (the method's γ applies over it)
    assert method_ppo("soft3", dataclasses.replace(SMALL, gamma=0.9)).gamma == 0.995
    with pytest.raises(ValueError, match="PPO settings differ in learning_rate"):
        train("skill2-reposition", method="soft3", envs=8, steps=48, out=out, progress=False, resume=True, threads=2,
              ppo=dataclasses.replace(SMALL, learning_rate=1e-3))


# ---- the CBF filter in the loop, and the soft penalties -------------------------------------------------
def test_soft1_never_calls_the_cbf_and_tsigl_always_does(monkeypatch):
    calls = []
    real = CBFFilter.__call__

    def spy(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(CBFFilter, "__call__", spy)
    rng = np.random.default_rng(0)
    for method, task_name, expected in [("tsigl", "skill2-reposition", 3), ("soft1", "skill2-reposition", 0),
                                        ("tsigl", "skill3-reorient", 3), ("soft3", "skill3-reorient", 0),
                                        ("e2e", "skill3-reorient", 0)]:
        calls.clear()
        task = _task(task_name, method)
        task.reset()
        for _ in range(3):
            r = task.step(rng.uniform(-1, 1, (N, task.num_actions)))
        assert len(calls) == expected, (method, task_name)
        assert (task.cbf is None) == (expected == 0)
        if expected == 0:
            assert not r.info["cbf_changed"].any() and not r.info["cbf_eps"].any()
        task.close()


def test_tsigl_friction_filters_gains_into_the_pyramid_in_the_loop(monkeypatch):
    results = []
    real = CBFFilter.__call__

    def spy(self, *args, **kwargs):
        results.append(real(self, *args, **kwargs))
        return results[-1]

    monkeypatch.setattr(CBFFilter, "__call__", spy)
    # goals far enough (2 cm) that K_max asks for tangential forces beyond the pyramid
    task = _task("skill2-reposition", "tsigl-friction", goal_pos_range=(0.02, 0.02, 0.01))
    task.reset()
    for _ in range(4):  # every gain at K_max: the filter must pull the commanded forces into the pyramid
        r = task.step(np.ones((N, task.num_actions)))
        assert not r.info["drop"].any()
    assert len(results) == 4
    for res in results:
        assert res.friction_after is not None
        assert np.all(res.friction_after >= -res.eps[:, None] - 1e-6)
        assert np.all(res.h_min_after >= -res.eps[:, None] - 1e-6)
    # the requested gains left the pyramid in some fingers, and the applied ones are the filtered ones
    assert any(np.any(res.friction_before < -1e-3) for res in results)
    np.testing.assert_allclose(task.K, results[-1].K)
    task.close()


def test_tsigl_safe_slack_decay_gets_the_gains_applied_before_each_step(monkeypatch):
    from tsigl.control.cbf_contact import ContactCBFFilter

    seen = []
    real = ContactCBFFilter.__call__

    def spy(self, k_rl, state, terms, touching=None, normal=None, k_prev=None, torque_limit=None):
        assert torque_limit is None  # no torque rows asked for
        seen.append((np.array(k_prev, copy=True), real(self, k_rl, state, terms, touching, normal, k_prev)))
        return seen[-1][1]

    monkeypatch.setattr(ContactCBFFilter, "__call__", spy)
    rng = np.random.default_rng(5)
    task = _task("skill2-reposition", "tsigl-safe", contact_decay=0.5, k_max=8000.0, **QUIET)
    assert task.cbf.rows.decay == 0.5
    task.reset()
    applied = [task.K.copy()]
    for _ in range(5):  # bang-bang gains over the whole wider range
        task.step(rng.choice([-1.0, 1.0], (N, task.num_actions)))
        applied.append(task.K.copy())
    assert len(seen) == 5
    for t, (k_prev, res) in enumerate(seen):
        np.testing.assert_allclose(k_prev, applied[t])  # the gains of the step before, not K_RL
        np.testing.assert_allclose(applied[t + 1], res.K)
    assert not np.allclose(applied[1], applied[2])  # the gains did change between the steps checked
    task.close()
    with pytest.raises(ValueError, match="contact_decay=0.5 needs the contact rows"):
        task_config("skill2-reposition", method="tsigl", contact_decay=0.5)
    with pytest.raises(ValueError, match=r"decay must be in \(0, 1\]"):
        task_config("skill2-reposition", method="tsigl-safe", contact_decay=0.0)


def test_tsigl_safe_torque_rows_get_the_motor_limits_and_keep_the_commanded_torques_in_them(monkeypatch):
    """contact_torque=φ: the filter gets each grasping joint's motor limit (the model's ctrlrange), and the
    torques FTODG commands at the filtered gains, at the filter's state, lie within φ of them."""
    from tsigl.control.cbf_contact import ContactCBFFilter
    from tsigl.control.ftodg import ftodg_apply
    from tsigl.hand import constants as C

    seen = []
    real = ContactCBFFilter.__call__

    def spy(self, k_rl, state, terms, touching=None, normal=None, k_prev=None, torque_limit=None):
        res = real(self, k_rl, state, terms, touching, normal, k_prev, torque_limit)
        seen.append((np.array(torque_limit, copy=True), ftodg_apply(state, terms, P=res.K).u, res.eps))
        return res

    monkeypatch.setattr(ContactCBFFilter, "__call__", spy)
    over = {}
    for torque in (None, 0.8):  # the same bang-bang gains over the wider range, without and with the rows
        seen.clear()
        rng = np.random.default_rng(6)
        # on grasp version 1's grasps and tsigl-safe revision 1's thumb, where the seeded case was measured
        task = _task("skill2-reposition", "tsigl-safe", contact_torque=torque, k_max=8000.0, grasp_version=1,
                     goal_pos_range=(0.004, 0.004, 0.002), thumb_f_d_scale=1.0, **QUIET)
        assert task.cbf.rows.torque_fraction == torque
        m = task.sim.base_model
        expected = np.zeros((3, 5))
        for i, f in enumerate(task.fingers):
            for j, name in enumerate(C.FINGER_JOINTS[f]):
                expected[i, j] = m.actuator_ctrlrange[m.actuator(C.actuator_name(name)).id, 1]
        task.reset()
        for _ in range(5):
            task.step(rng.choice([-1.0, 1.0], (N, task.num_actions)))
        assert len(seen) == 5
        over[torque] = 0
        for limit, u, eps in seen:
            if torque is None:
                assert limit.shape == ()  # None: no limits passed
                over[None] += int((np.abs(u) > 0.8 * expected + 1e-6).any(axis=(1, 2)).sum())
                continue
            np.testing.assert_allclose(limit, expected)
            ok = eps == 0
            assert ok.sum() >= 3
            over[torque] += int((np.abs(u[ok]) > 0.8 * limit + 1e-6).any(axis=(1, 2)).sum())
        task.close()
    assert over[None] >= 3 and over[0.8] == 0  # the plain rows let such torques through, the torque rows do not
    with pytest.raises(ValueError, match="contact_torque=0.8 needs the contact rows"):
        task_config("skill2-reposition", method="tsigl", contact_torque=0.8)
    with pytest.raises(ValueError, match="torque_fraction must be None"):
        task_config("skill2-reposition", method="tsigl-safe", contact_torque=1.2)


def _substep_forces(task, steps, actions_fn):
    """Per physics step: (projected grasp force (N, F) applied by FTODG, the CBF's ε of that step)."""
    from tsigl.control.cbf import static_tip_forces

    out, ctrl = [], task.sim.control_fn

    def hook(sim):
        u = ctrl(sim)
        st, res = task.controller.hand_state(), task.controller.last
        p = np.einsum("nfk,nfk->nf", static_tip_forces(st.J, res.u), res.terms.l_n)
        out.append((p, task._substep_eps.copy()))
        return u

    task.sim.control_fn = hook
    task.reset()
    for t in range(steps):
        task.step(actions_fn(t))
    return out


def test_cbf_at_the_physics_rate_holds_the_band_between_policy_steps():
    rng = np.random.default_rng(3)
    acts = [rng.choice([-1.0, 1.0], (8, 9)) for _ in range(12)]  # bang-bang gains: fast force changes
    lo, hi = 4.0, 25.0
    per_rate = {}
    for rate in ("control", "physics"):
        task = _task("skill2-reposition", "tsigl", n=8, cbf_rate=rate, goal_pos_range=(0.02, 0.02, 0.01), **QUIET)
        assert (task.controller.gain_filter is not None) == (rate == "physics")
        rec = _substep_forces(task, 12, lambda t: acts[t])
        assert len(rec) == 12 * task.config.substeps
        p = np.stack([r[0] for r in rec])
        eps = np.stack([r[1] for r in rec])[:, :, None]
        per_rate[rate] = (np.minimum(p - (lo - eps), (hi + eps) - p)).min()
        task.close()
    # at the physics rate every physics step is inside the band (up to ε); once per control step is not
    assert per_rate["physics"] >= -1e-6
    assert per_rate["control"] < -0.1
    with pytest.raises(ValueError, match="cbf_rate must be 'control' or 'physics'"):
        task_config("skill2-reposition", cbf_rate="always")
    with pytest.raises(ValueError, match="cbf_rate='physics' needs use_cbf=True"):
        task_config("skill2-reposition", method="soft1", cbf_rate="physics")


def test_soft_band_and_drop_penalties():
    # a narrow band and the largest gains: the predicted forces leave it, and the penalty is weight × violation
    task = _task("skill2-reposition", "soft1", f_min=5.0, f_max=14.0, randomize=False, action_filter=1.0, **QUIET)
    task.reset()
    r = task.step(np.ones((N, 9)))
    bv = r.info["band_violation"]
    assert bv.max() > 0.1 and not r.info["cbf_changed"].any()
    np.testing.assert_allclose(r.info["reward/band"], -SOFT_BAND_PENALTY * bv)
    np.testing.assert_allclose(task.K, task.gains_from_actions(np.ones((N, 9))))  # unfiltered gains run
    # a drop pays r_drop (soft2: three times soft1's)
    for method in ("soft1", "soft2"):
        t = _task("skill2-reposition", method, randomize=False)
        t.reset()
        q, v = t.sim.get_state()
        q[2, t.sim.obj_qpos_adr + 2] += 0.3
        t.sim.set_state([2], q[[2]], v[[2]])
        r = t.step(np.zeros((N, 9)))
        assert r.info["drop"].tolist() == [False, False, True, False]
        assert r.info["reward/drop"].tolist() == [0.0, 0.0, t.config.reward.r_drop, 0.0]
        assert t.config.reward.r_drop == {"soft1": SOFT_R_DROP, "soft2": 3 * SOFT_R_DROP}[method]
        t.close()
    task.close()


# ---- end-to-end -----------------------------------------------------------------------------------------
def test_pd_torques_by_hand():
    u = pd_torques(np.zeros((1, 4)), np.array([[0.0, 0.0, 0.0, 2.0]]), np.array([[2.0, -2.0, 0.1, 0.0]]),
                   kp=1.0, kd=0.1, limit=np.array([0.9, 0.9, 0.9, 0.15]))
    np.testing.assert_allclose(u, [[0.9, -0.9, 0.1, -0.15]])
    with pytest.raises(ValueError, match="kp must be > 0"):
        E2EConfig(kp=0.0)


def test_mat_to_quat_round_trip():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(200, 4))
    q[:3] = [[0, 1, 0, 0], [0, 0, 1e-9, 1], [1, 0, 0, 0]]  # 180° turns and the identity
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1, 1)
    got = mat_to_quat(quat_to_mat(q))
    np.testing.assert_allclose(np.abs(np.sum(got * q, 1)), 1.0, atol=1e-9)  # same rotation, up to sign
    np.testing.assert_allclose(quat_to_mat(got), quat_to_mat(q), atol=1e-9)
    assert (got[:, 0] >= 0).all()


def test_e2e_action_space_targets_and_pd_limits():
    task = _task("skill3-reorient", "e2e", randomize=False, action_filter=1.0, **QUIET)
    task.reset()
    lo, hi = task.sim.jnt_range[:, 0], task.sim.jnt_range[:, 1]
    assert task.num_actions == 22 and (hi > lo).all()
    np.testing.assert_array_equal(task.targets_from_actions(np.ones((N, 22))), np.broadcast_to(hi, (N, 22)))
    np.testing.assert_array_equal(task.targets_from_actions(-np.ones((N, 22))), np.broadcast_to(lo, (N, 22)))
    rnd = task.targets_from_actions(np.random.default_rng(0).uniform(-1, 1, (1000, 22)))
    assert ((rnd >= lo) & (rnd <= hi)).all()
    np.testing.assert_allclose(task.targets_from_actions(np.zeros((1, 22)))[0], (lo + hi) / 2)
    # at reset the targets are the joint posture, and its actions map back onto it
    q0 = task.sim.qpos[:, task.sim.hand_qpos_adr]
    np.testing.assert_allclose(task.pd.target, np.clip(q0, lo, hi))
    np.testing.assert_allclose(task.targets_from_actions(_hold(task)), np.clip(q0, lo, hi), atol=1e-12)
    # +1 for every joint (no filter, noise or latency): the targets are the upper limits; the PD saturates
    task.step(np.ones((N, 22)))
    np.testing.assert_array_equal(task.pd.target, np.broadcast_to(hi, (N, 22)))
    u = task.pd.last_torques
    limit = task.sim.torque_limit
    assert (np.abs(u) <= limit).all() and np.isclose(np.abs(u), limit).any()
    np.testing.assert_allclose(task.sim.ctrl[:, task.sim.actuator_ids], u)  # these are what the motors got
    q, qd = task.sim.qpos[:, task.sim.hand_qpos_adr], task.sim.qvel[:, task.sim.hand_dof_adr]
    raw = task.e2e.kp * (hi - q) - task.e2e.kd * qd
    assert (np.abs(raw) > limit).any()  # unclipped, they would exceed the motors
    np.testing.assert_allclose(task.pd.torques(), np.clip(raw, -limit, limit))
    task.close()


def test_e2e_moving_average_of_targets():
    # action_filter 0.5; on grasp version 1, where no env is reset within the step (a reset restarts its filter)
    task = _task("skill3-reorient", "e2e-nograv", randomize=False, grasp_version=1, **QUIET)
    task.reset()
    t0 = task.pd.target.copy()
    a = np.random.default_rng(2).uniform(-1, 1, (N, 22))
    task.step(a)
    lo, hi = task.sim.jnt_range[:, 0], task.sim.jnt_range[:, 1]
    np.testing.assert_allclose(task.pd.target, 0.5 * task.targets_from_actions(a) + 0.5 * t0)
    assert ((task.pd.target >= lo) & (task.pd.target <= hi)).all()
    task.close()


def test_e2e_gravity_per_method():
    scene_g = np.array(HandConfig().gravity)
    assert scene_g[2] > 9
    rise = {}
    for method in END_TO_END_METHODS:
        task = make_task("skill3-reorient", autoreset=False,
                         config=task_config("skill3-reorient", method=method, n_envs=N, threads=2, randomize=False,
                                            objects=("cube",), **QUIET))
        task.reset()
        g = np.stack([m.opt.gravity for m in task.sim.models])
        expect = np.zeros(3) if method == "e2e-nograv" else scene_g
        np.testing.assert_array_equal(g, np.broadcast_to(expect, (N, 3)))
        z0 = task.sim.readout(task.fingers).obj_pos[:, 2].copy()
        hold = _hold(task)
        for _ in range(6):  # 0.3 s holding the reset posture: no squeeze, only the weight differs
            task.step(hold)
        rise[method] = task.sim.readout(task.fingers).obj_pos[:, 2] - z0
        assert np.array_equal(np.stack([m.opt.gravity for m in task.sim.models]), g)  # resets keep it
        task.close()
    assert np.abs(rise["e2e-nograv"]).max() < 0.002  # it stays put
    assert rise["e2e"].mean() > 0.05  # it falls away from the palm (+z), unless a grasp wedges it


@pytest.mark.parametrize("method", END_TO_END_METHODS)
def test_e2e_drop_detected_and_reset(method):
    task = _task("skill3-reorient", method, randomize=False, **QUIET)
    task.reset()
    q, v = task.sim.get_state()
    adr = task.sim.obj_qpos_adr
    q[1, adr:adr + 3] += [0.0, 0.0, 0.3]
    task.sim.set_state([1], q[[1]], v[[1]])
    r = task.step(_hold(task))
    assert r.info["drop"].tolist() == [False, True, False, False]
    assert r.terminated.tolist() == [False, True, False, False] and not r.truncated.any()
    assert r.info["reward/drop"].tolist() == [0.0, E2E_R_DROP, 0.0, 0.0]
    assert task.drops_total == 1 and r.info["final_successes"].tolist() == [-1, 0, -1, -1]
    # autoreset put env 1 back into its grasp, with the targets at its posture
    tips = task.sim.readout(task.fingers).tips[1]
    assert np.linalg.norm(tips - task.sim.readout(task.fingers).obj_pos[1], axis=-1).max() < task.obj_reach[1]
    np.testing.assert_allclose(task.pd.target[1], np.clip(task.sim.qpos[1, task.sim.hand_qpos_adr], *task.sim.jnt_range.T))
    task.close()


def test_e2e_observation_reward_and_info_values():
    task = _task("skill3-reorient", "e2e-nograv", randomize=False, **QUIET)
    obs = task.reset()
    s = task.sim
    lo, hi = s.jnt_range[:, 0], s.jnt_range[:, 1]
    q = s.qpos[:, s.hand_qpos_adr]
    assert obs.shape == (N, 120) and task.obs_dim == 120
    np.testing.assert_allclose(obs[:, :22], 2 * (q - lo) / (hi - lo) - 1, atol=1e-6)
    np.testing.assert_allclose(obs[:, -22:], _hold(task), atol=1e-6)  # last actions = the posture's
    r_obj = s.readout(task.fingers).obj_rot
    rel = obs[:, 64:68].astype(float)  # the relative rotation quaternion R_obj R_dᵀ
    np.testing.assert_allclose(2 * np.arccos(np.clip(rel[:, 0], -1, 1)), rotation_angle(task.R_d, r_obj), atol=1e-5)
    a = np.random.default_rng(3).uniform(-1, 1, (N, 22))
    r = task.step(a)
    e = task.e2e
    rd = s.readout(task.fingers)
    np.testing.assert_allclose(r.info["reward/rot"], 1.0 / (r.info["error"] + e.rot_eps))
    np.testing.assert_allclose(r.info["reward/action"], -2e-4 * (a ** 2).sum(1))
    np.testing.assert_allclose(r.info["reward/dist"], -10.0 * np.linalg.norm(rd.obj_pos - task.x_d, axis=1))
    np.testing.assert_allclose(r.reward, sum(v for k, v in r.info.items() if k.startswith("reward/")))
    np.testing.assert_allclose(r.info["error"], rotation_angle(task.R_d, rd.obj_rot))
    assert not r.info["cbf_changed"].any() and not r.info["cbf_eps"].any() and not r.info["band_violation"].any()
    for k in ("success", "drop", "timeout", "successes", "final_successes"):
        assert r.info[k].shape == (N,)
    np.testing.assert_allclose(r.obs[:, -22:], a)
    task.close()


def test_e2e_same_seed_same_trajectory():
    def roll():
        task = _task("skill3-reorient", "e2e", seed=5)
        out = [task.reset()]
        rng = np.random.default_rng(0)
        for _ in range(3):
            r = task.step(rng.uniform(-1, 1, (N, 22)))
            assert np.isfinite(r.obs).all() and np.isfinite(r.reward).all() and r.obs.dtype == np.float32
            out.append(r.obs)
        task.close()
        return np.stack(out)

    a, b = roll(), roll()
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[-1], a[0])


def test_bench_filters_reports_every_method_against_tsigl():
    from tsigl.bench.filters import run

    r = run(n_envs=2, nstep=1, threads=1, repeats=1, methods=("tsigl", "tsigl-friction"))
    assert r["baseline"] == "tsigl" and r["tsigl_ratio"] == 1.0
    assert r["tsigl_sps"] > 0 and r["tsigl-friction_sps"] > 0
    assert r["tsigl-friction_ratio"] == pytest.approx(r["tsigl-friction_sps"] / r["tsigl_sps"], rel=0.01)
    with pytest.raises(ValueError, match="at least one method"):
        run(methods=())


def test_tsigl_safe_reads_the_fingertip_contacts_and_ramps_the_target():
    """The contact sensing the filter gets is MuJoCo's own contacts of the current state, the filtered
    commanded forces meet the rows about those normals, and the VF target moves at most 2 mm per step."""
    import mujoco

    from tsigl.control import cbf as cbf_mod
    from tsigl.control import cbf_contact as cc
    from tsigl.hand import constants as HC

    task = _task("skill2-reposition", "tsigl-safe", n=4, **QUIET)
    task.reset()
    step = task.config.controller.goal_ramp_speed * task.config.physics.control_dt
    for _ in range(12):
        before = task.x_ref.copy()
        k_rl = task.gains_from_actions(np.ones((4, 9)))
        task.step(np.ones((4, 9)))
        moved = np.linalg.norm(task.x_ref - before, axis=1)
        assert np.all(moved <= step + 1e-12) or task.episode_length.min() <= 1
    tc = task.sim.tip_contacts(task.fingers)
    for i in range(4):
        m, d = task.sim.models[i], task.sim.data(i)
        mujoco.mj_forward(m, d)
        og = m.geom(HC.OBJECT_GEOM).id
        for fi, f in enumerate(task.fingers):
            bodies = {m.body(HC.PREFIX + b).id for b in HC.FINGER_BODY_PREFIXES[f]}
            cons = [c for c in d.contact[:d.ncon] if og in (c.geom1, c.geom2)
                    and m.geom_bodyid[c.geom2 if c.geom1 == og else c.geom1] in bodies]
            assert tc.touching[i, fi] == bool(cons)
            if cons:
                deepest = min(cons, key=lambda c: c.dist)
                n_in = deepest.frame[:3] * (1.0 if deepest.geom2 == og else -1.0)
                np.testing.assert_allclose(tc.normal[i, fi], n_in, atol=1e-9)
    # the filter's result for this state meets the contact rows about the sensed normals
    state, terms = task._terms(task.x_ref)
    res = task._filter(k_rl, state, terms)
    F0, Cm = cbf_mod.grasp_force_model(state, terms, task.config.ftodg, "reposition")
    rows, lower = cc.contact_rows(F0, Cm, cc.contact_normals(terms.l_n, tc.touching, tc.normal), task.config.contact_rows)
    assert np.all(np.einsum("nfrg,nfg->nfr", rows, res.K) - lower >= -res.eps[:, None, None] - 1e-6)


def test_every_table_of_methods_is_read_from_their_records():
    """A method is one record (tsigl.tasks.methods.METHOD_RECORDS): the task fields, skills, PPO settings,
    labels, plot styles, speed factors and the filter benchmark's list all come from it, so a new record
    appears in each of them with nothing else edited."""
    from tsigl.bench.filters import METHODS as BENCHED
    from tsigl.experiments.catalog import METHOD_LABELS
    from tsigl.experiments.estimate import METHOD_SPEED_FACTOR
    from tsigl.tasks.methods import END_TO_END_METHODS, METHOD_RECORDS
    from tsigl.viz.plots import METHOD_STYLES

    assert list(METHODS) == list(METHOD_RECORDS)
    for name, m in METHOD_RECORDS.items():
        assert m.name == name
        assert {k: METHODS[name][k] for k in m.fields} == m.fields
        assert METHOD_SKILLS[name] == m.skills and METHOD_LABELS[name] == m.label
        assert METHOD_PPO.get(name, {}) == m.ppo and METHOD_SPEED_FACTOR.get(name, 1.0) == m.speed_factor
        assert (name in END_TO_END_METHODS) == m.end_to_end and (name in BENCHED) == m.benched
        assert METHOD_STYLES.get(name) == m.style
    # the values the tables had before the records existed
    assert METHOD_PPO == {"soft3": {"gamma": 0.995}} and END_TO_END_METHODS == ("e2e", "e2e-nograv")
    assert BENCHED == ("tsigl", "tsigl-friction", "tsigl-safe", "soft1")
    assert METHOD_SPEED_FACTOR == {"soft1": 1.2, "soft2": 1.2, "soft3": 1.2, "e2e": 0.9, "e2e-nograv": 0.9}
