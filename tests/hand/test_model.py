"""The edited Shadow Hand: actuation, gravity direction, contact sanity, and the object catalog."""

import mujoco
import numpy as np
import pytest

from tsigl.hand import constants as C
from tsigl.hand.hands import build_hand_model
from tsigl.hand.model import PALM_NORMAL, HandConfig
from tsigl.objects import ALL_OBJECTS, build_scene, get_object, resolve_objects, sample_object


@pytest.fixture(scope="module")
def hand():
    return build_hand_model()


def test_one_motor_per_hand_joint_and_no_tendons(hand):
    assert hand.ntendon == 0
    assert hand.nu == len(C.HAND_JOINTS) == 22
    driven = sorted(int(hand.actuator_trnid[a, 0]) for a in range(hand.nu))
    assert driven == sorted(hand.joint(C.PREFIX + j).id for j in C.HAND_JOINTS)
    for a in range(hand.nu):
        assert hand.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert hand.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE  # a motor: no position servo
        joint = hand.joint(int(hand.actuator_trnid[a, 0])).name.removeprefix(C.PREFIX)
        assert hand.actuator_ctrlrange[a, 1] == pytest.approx(C.TORQUE_LIMITS[joint])
    # wrist removed: every joint is a hand joint
    assert hand.njnt == 22


def test_gravity_points_along_palm_normal_away_from_palm(hand):
    g = hand.opt.gravity
    assert np.allclose(g / np.linalg.norm(g), PALM_NORMAL)
    # the palm faces +z: flexing the index MCP joint moves its tip towards +z
    d = mujoco.MjData(hand)
    mujoco.mj_kinematics(hand, d)
    z0 = d.site(C.TIP_SITES["ff"]).xpos[2]
    d.qpos[hand.joint(C.PREFIX + "FFJ2").qposadr[0]] = 1.2
    mujoco.mj_kinematics(hand, d)
    assert d.site(C.TIP_SITES["ff"]).xpos[2] > z0 + 0.03


def test_zero_gravity_config():
    m = build_hand_model(HandConfig(gravity=(0.0, 0.0, 0.0)))
    assert np.allclose(m.opt.gravity, 0.0)
    with pytest.raises(ValueError, match="cone"):
        HandConfig(cone="round")


def test_thumb_bug_geoms_do_not_collide(hand):
    for g in range(hand.ngeom):
        if hand.geom(g).name.startswith(C.PREFIX + "V_"):
            assert hand.geom_contype[g] == 0 and hand.geom_conaffinity[g] == 0


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_every_object_compiles_with_valid_mass_and_inertia(name):
    obj = get_object(name)
    m = build_scene(obj)
    b = m.body("object").id
    assert m.body_mass[b] == pytest.approx(obj.mass)
    inertia = m.body_inertia[b]
    assert (inertia > 0).all()
    i1, i2, i3 = np.sort(inertia)
    assert i1 + i2 >= i3 * (1 - 1e-9)  # triangle inequality of a physical body
    # the object is about the size of a three-finger grasp
    assert 0.008 < obj.half_extents.max() < 0.05


def test_sampled_primitives_vary_and_stay_in_range():
    rng = np.random.default_rng(0)
    sizes = {sample_object("cylinder", rng).size for _ in range(5)}
    assert len(sizes) == 5
    for s in sizes:
        assert 0.016 <= s[0] <= 0.022


def test_unknown_object_lists_valid_names():
    with pytest.raises(ValueError, match="valid names: .*tuna_can"):
        get_object("banana")
    assert resolve_objects("eval") == ("tuna_can", "spam_can", "triangular_prism", "mustard_bottle")


def test_object_rests_on_open_palm_with_gravity_reversed():
    """Sanity check of contacts: gravity towards the palm, a cube placed on it stays there for 1 s."""
    cfg = HandConfig(gravity=(0.0, 0.0, -9.81))
    cube = get_object("cube")
    start = np.array([1.003, 0.925, 0.151 + cube.size[2] + 0.001])  # clear of the thumb
    m = build_scene(cube, cfg, pos=start)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 100)  # 0.2 s to settle onto the palm
    settled = d.body("object").xpos.copy()
    assert np.linalg.norm(settled - start) < 0.01
    mujoco.mj_step(m, d, int(1.0 / m.opt.timestep))
    pos = d.body("object").xpos
    assert np.linalg.norm(pos - settled) < 0.001, pos - settled
    assert abs(d.body("object").cvel[3:]).max() < 1e-2
    touching = {m.geom(c.geom1).name for c in d.contact[: d.ncon]} | {m.geom(c.geom2).name for c in d.contact[: d.ncon]}
    assert "robot0:C_palm0" in touching
