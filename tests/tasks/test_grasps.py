"""Initial grasps and the FTODG controller in MuJoCo: contact, penetration, holding under gravity."""

import mujoco
import numpy as np
import pytest

from tsigl.control.ftodg import FTODGConfig
from tsigl.hand import constants as C
from tsigl.objects import ALL_OBJECTS, build_scene
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.tasks.controller import ControllerConfig, FTODGController
from tsigl.hand.model import HandConfig
from tsigl.tasks.grasps import (
    FINGER_SETS as LAYOUT_FINGER_SETS,
    LAYOUTS,
    MAX_PENETRATION,
    PACKAGED_DIR,
    GraspConfig,
    _key,
    contact_report,
    in_reach,
    load_or_make_grasps,
    make_grasps,
)

FINGER_SETS = [("th", "ff", "mf"), ("th", "ff", "mf", "rf")]


# a fresh grasp cache: the grasps here are generated, as on a user's first run
pytestmark = pytest.mark.usefixtures("fresh_grasp_cache")


def test_jacobian_transpose_maps_tip_force_to_joint_torque():
    """J_iᵀ F equals the generalized force MuJoCo computes for F applied at the tip site."""
    m = build_scene("cylinder")
    sim = BatchSim(m, SimConfig(n_envs=1, threads=1))
    rng = np.random.default_rng(1)
    q = sim.qpos.copy()
    q[0, sim.hand_qpos_adr] = rng.uniform(sim.jnt_range[:, 0], sim.jnt_range[:, 1])
    sim.set_state([0], q)
    r = sim.readout(C.FINGERS)
    d = sim.data(0)
    for fi, f in enumerate(C.FINGERS):
        force = rng.normal(size=3)
        qfrc = np.zeros(m.nv)
        body = m.site_bodyid[m.site(C.TIP_SITES[f]).id]
        mujoco.mj_applyFT(m, d, force, np.zeros(3), r.tips[0, fi], body, qfrc)
        tau = r.J[0, fi].T @ force
        joints = [sim.hand_dof_adr[C.HAND_JOINTS.index(j)] for j in C.FINGER_JOINTS[f]]
        np.testing.assert_allclose(tau[: len(joints)], qfrc[joints], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("fingers", FINGER_SETS, ids=["3f", "4f"])
def test_cached_grasps_touch_without_penetration_and_hold_for_3s(fingers):
    """Every cached grasp of every object: all tips touch, <1 mm penetration, held 3 s under gravity."""
    sets = {name: load_or_make_grasps(name, fingers) for name in ALL_OBJECTS}
    models, qpos, names, half, springs = [], [], [], [], []
    for name, g in sets.items():
        assert len(g) >= 1, name
        models += g.models()
        qpos.append(g.qpos)
        springs.append(g.hand_q())
        names += [name] * len(g)
        half += [o.half_extents.max() for o in g.objects]
    qpos = np.concatenate(qpos)
    n = len(models)
    sim = BatchSim(models, SimConfig(n_envs=n, seed=0, joint_stiffness=0.25, randomization=RandomizationConfig()))
    idx = np.arange(n)
    sim.set_state(idx, qpos)
    sim.set_spring_reference(idx, np.concatenate(springs))
    for i in range(n):
        touching, deepest = contact_report(sim, i, fingers)
        assert touching == set(fingers), (names[i], touching)
        assert deepest <= MAX_PENETRATION, (names[i], deepest)
    ctrl = FTODGController(sim, ControllerConfig(ftodg=FTODGConfig(fingers=fingers, f_d=400.0, damping=0.05)))
    sim.control_fn = ctrl
    half = np.array(half)
    held = np.ones(n, dtype=bool)
    for _ in range(30):  # 3 s in 0.1 s chunks: the object must stay in reach the whole time
        sim.step(50)
        r = sim.readout(fingers)
        held &= in_reach(r.tips, r.obj_pos, half)
    sim.close()
    dropped = sorted({names[i] for i in np.flatnonzero(~held)})
    assert held.all(), f"dropped: {dropped}"


def test_released_object_falls_out_of_reach():
    """The reach check can fail: with the fingers limp, gravity takes the object away."""
    g = load_or_make_grasps("cylinder", ("th", "ff", "mf"))
    sim = BatchSim(g.models()[:1], SimConfig(n_envs=1, threads=1, randomization=RandomizationConfig(enabled=False)))
    sim.set_state([0], g.qpos[:1])
    sim.step(250, ctrl=np.zeros((1, sim.nu)))
    r = sim.readout(("th", "ff", "mf"))
    assert not in_reach(r.tips, r.obj_pos, g.objects[0].half_extents.max())[0]


def test_packaged_grasps_match_the_current_configs():
    """Every default grasp set ships with the package under the key of the current code's settings;
    a change to anything the states depend on must come with ``python -m tsigl.tasks.grasps``."""
    missing = [(name, fingers, v) for v in LAYOUTS for fingers in LAYOUT_FINGER_SETS for name in ALL_OBJECTS
               if not (PACKAGED_DIR / _key(name, GraspConfig(fingers=fingers, version=v), HandConfig())).exists()]
    assert not missing, f"stale packaged grasps, run python -m tsigl.tasks.grasps VERSION: {missing}"


def test_generation_from_scratch_gives_touching_grasps():
    """The generator itself (the packaged sets skip it): a small run yields verified grasps."""
    g = make_grasps("cylinder", GraspConfig(count=2, seed=3))
    assert 1 <= len(g) <= 2
    sim = BatchSim(g.models(), SimConfig(n_envs=len(g), threads=1, randomization=RandomizationConfig(enabled=False)))
    sim.set_state(np.arange(len(g)), g.qpos)
    for i in range(len(g)):
        touching, deepest = contact_report(sim, i, g.fingers)
        assert touching == set(g.fingers) and deepest <= MAX_PENETRATION
    sim.close()
