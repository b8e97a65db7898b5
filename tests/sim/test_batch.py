"""Batched simulator: determinism, randomization, resets, latency, hooks and input validation."""

import numpy as np
import pytest

from tsigl.objects import build_scene
from tsigl.sim import BatchSim, DelayLine, RandomizationConfig, SimConfig


@pytest.fixture(scope="module")
def scene():
    return build_scene("cylinder")


def _run(scene, seed, steps=200):
    sim = BatchSim(scene, SimConfig(n_envs=4, threads=2, seed=seed, joint_stiffness=0.05))
    rng = np.random.default_rng(123)
    ctrl = rng.uniform(-0.2, 0.2, (4, sim.nu))
    for _ in range(steps // 10):
        sim.step(10, ctrl=ctrl)
    q, v = sim.get_state()
    params = sim.physics_params()
    sim.close()
    return q, v, params


def test_same_seed_same_state_different_seed_different_params(scene):
    q1, v1, p1 = _run(scene, 7)
    q2, v2, p2 = _run(scene, 7)
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(v1, v2)
    _, _, p3 = _run(scene, 8, steps=10)
    for key in ("tip_friction", "object_mass", "joint_damping", "joint_stiffness"):
        assert not np.allclose(p1[key], p3[key]), key
    # and envs differ from each other within one seed
    assert np.unique(p1["tip_friction"]).size == 4


def test_randomization_respects_ranges(scene):
    r = RandomizationConfig(object_mass_scale=(0.9, 1.1), joint_damping_scale=(0.5, 2.0))
    sim = BatchSim(scene, SimConfig(n_envs=16, threads=1, randomization=r))
    p = sim.physics_params()
    base = scene.body_mass[scene.body("object").id]
    assert (p["object_mass"] >= 0.9 * base - 1e-12).all() and (p["object_mass"] <= 1.1 * base + 1e-12).all()
    assert (p["joint_damping"] >= 0.05 - 1e-12).all() and (p["joint_damping"] <= 0.2 + 1e-12).all()
    off = BatchSim(scene, SimConfig(n_envs=2, threads=1, randomization=RandomizationConfig(enabled=False)))
    assert np.allclose(off.physics_params()["tip_friction"], scene.geom_friction[scene.geom("object").id, 0])


def test_threads_do_not_change_results(scene):
    out = []
    for threads in (1, 2):
        sim = BatchSim(scene, SimConfig(n_envs=5, threads=threads, seed=3))
        sim.step(30, ctrl=np.full((5, sim.nu), 0.05))
        out.append(sim.get_state()[0])
        sim.close()
    np.testing.assert_array_equal(out[0], out[1])


def test_reset_subset_only_touches_those_envs(scene):
    sim = BatchSim(scene, SimConfig(n_envs=4, threads=1))
    q0, _ = sim.get_state()
    sim.step(50, ctrl=np.full((4, sim.nu), 0.1))
    q1, _ = sim.get_state()
    sim.set_state([1, 3], q0[[1, 3]])
    q2, v2 = sim.get_state()
    np.testing.assert_array_equal(q2[[1, 3]], q0[[1, 3]])
    np.testing.assert_array_equal(q2[[0, 2]], q1[[0, 2]])
    assert np.all(v2[[1, 3]] == 0)


def test_control_hook_runs_every_physics_step(scene):
    sim = BatchSim(scene, SimConfig(n_envs=3, threads=1))
    calls = []

    def hook(s):
        calls.append(s.time.copy())
        return np.zeros((s.n, s.nu))

    sim.control_fn = hook
    sim.step(7)
    assert len(calls) == 7
    # each call sees the state after the previous physics step
    np.testing.assert_allclose(np.diff([c[0] for c in calls]), sim.dt)


def test_jacobian_matches_finite_differences(scene):
    import mujoco

    sim = BatchSim(scene, SimConfig(n_envs=1, threads=1))
    q = sim.qpos.copy()
    rng = np.random.default_rng(0)
    q[0, sim.hand_qpos_adr] = rng.uniform(sim.jnt_range[:, 0], sim.jnt_range[:, 1])
    sim.set_state([0], q)
    r = sim.readout(("th", "ff", "mf", "rf", "lf"))
    m, d = sim.models[0], sim.data(0)
    h = 1e-6
    for fi, f in enumerate(r.fingers):
        for k in range(r.J.shape[-1]):
            j = sim.finger_joint_index[sim.finger_indices((f,))[0], k]
            if j < 0:
                assert np.all(r.J[0, fi, :, k] == 0)
                continue
            adr = sim.hand_qpos_adr[j]
            tips = []
            for s in (+h, -h):
                d.qpos[:] = q[0]
                d.qpos[adr] += s
                mujoco.mj_kinematics(m, d)
                tips.append(d.site_xpos[sim._tip_site_ids[sim.finger_indices((f,))[0]]].copy())
            fd = (tips[0] - tips[1]) / (2 * h)
            np.testing.assert_allclose(r.J[0, fi, :, k], fd, atol=1e-7)


def test_latency_delays_by_exactly_k_steps():
    for k in (0, 1, 3):
        line = DelayLine(n_envs=2, dim=1, max_latency=3)
        line.set_latency(np.array([k, 0]))
        seen = [line.push(np.array([[t], [t]], dtype=float)) for t in range(1, 10)]
        env0 = [s[0, 0] for s in seen]
        # value pushed at step t is seen at step t + k (before that, the zero-initialized history)
        assert env0[k:] == list(range(1, 10 - k)), (k, env0)
        assert [s[1, 0] for s in seen] == list(range(1, 10))


def test_bad_input_is_rejected(scene):
    with pytest.raises(ValueError, match="n_envs"):
        SimConfig(n_envs=-1)
    with pytest.raises(ValueError, match="threads"):
        SimConfig(threads=0)
    sim = BatchSim(scene, SimConfig(n_envs=2, threads=1))
    bad = np.zeros((2, sim.nu))
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sim.step(1, ctrl=bad)
    with pytest.raises(ValueError, match="shape"):
        sim.step(1, ctrl=np.zeros((3, sim.nu)))
    with pytest.raises(ValueError, match="nsteps"):
        sim.step(0)
    with pytest.raises(ValueError, match="env indices"):
        sim.set_state([5], sim.qpos[:1])
    with pytest.raises(ValueError, match="latency"):
        DelayLine(2, 1, max_latency=1).set_latency(2)


def test_state_dict_round_trip_continues_bit_for_bit_and_refuses_other_envs(scene):
    def sim_at(seed):
        sim = BatchSim(scene, SimConfig(n_envs=3, threads=2, seed=seed, joint_stiffness=0.05))
        sim.set_state(np.arange(3), sim.qpos.copy(), randomize=True)
        return sim

    a = sim_at(7)
    ctrl = np.random.default_rng(1).uniform(-0.2, 0.2, (3, a.nu))
    a.step(20, ctrl=ctrl)
    state = a.state_dict()
    a.step(30, ctrl=-ctrl)
    b = sim_at(8)  # other randomized physics and another random stream, until loaded
    b.load_state_dict(state)
    b.step(30, ctrl=-ctrl)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)
    assert all(np.array_equal(v, b.physics_params()[k]) for k, v in a.physics_params().items())
    assert a.rng.uniform() == b.rng.uniform()
    c = sim_at(8)  # the same positions and velocities under its own randomized physics: another motion
    c.set_state(np.arange(3), state["rows"][0][:, 1:1 + c.nq], state["rows"][0][:, 1 + c.nq:1 + c.nq + c.nv])
    c.step(30, ctrl=-ctrl)
    assert not np.allclose(a.qpos, c.qpos)
    small = BatchSim(scene, SimConfig(n_envs=2, threads=2))
    with pytest.raises(ValueError, match="simulation rows"):
        small.load_state_dict(state)
    with pytest.raises(ValueError, match="keys rows, models, ctrl, rng"):
        small.load_state_dict({"rows": []})
    for s in (a, b, c, small):
        s.close()
