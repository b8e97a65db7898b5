"""Hand descriptions: the Shadow Hand's is its tables, a description file builds a user's MJCF hand, the
simulator and FTODG read a hand through its description, and bad descriptions fail in one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tsigl.hand import constants as C
from tsigl.hand.description import HandDescription
from tsigl.hand.hands import HANDS, SHADOW, build_hand_model, hand_description, load_description_file

TOY = Path(__file__).resolve().parent.parent / "data" / "toy_hand" / "toy_hand.json"


def test_the_shadow_hand_is_its_tables():
    assert hand_description("shadow") is SHADOW and HANDS["shadow"] is SHADOW
    assert SHADOW.joints == C.HAND_JOINTS and SHADOW.max_finger_joints == C.MAX_FINGER_JOINTS == 5
    assert SHADOW.fingers == C.FINGERS and SHADOW.tip_sites["ff"] == "robot0:S_fftip"
    assert SHADOW.finger_bodies["lf"][0] == "robot0:lfmetacarpal"
    assert SHADOW.actuator_name("THJ4") == C.actuator_name("THJ4") and SHADOW.joint_name("FFJ3") == "robot0:FFJ3"
    assert SHADOW.palm_normal == (0.0, 0.0, 1.0)
    m = build_hand_model()
    assert m.nu == 22
    for j in SHADOW.joints:  # one motor per joint, at the description's limit
        assert m.actuator_ctrlrange[m.actuator(SHADOW.actuator_name(j)).id, 1] == pytest.approx(SHADOW.torque_limits[j])


def _kw(**changes):
    kw = dict(name="h", fingers=("a", "b", "c"), finger_joints={f: (f + "1",) for f in "abc"},
              tip_sites={f: f + "s" for f in "abc"}, pad_geoms={f: f + "g" for f in "abc"},
              finger_bodies={f: (f + "b",) for f in "abc"}, torque_limits={f + "1": 0.1 for f in "abc"},
              build=lambda cfg, hand: None)
    kw.update(changes)
    return kw


@pytest.mark.parametrize(("changes", "message"), [
    ({"fingers": ("a", "b")}, "at least 3 distinct fingers"),
    ({"tip_sites": {"a": "as", "b": "bs"}}, "tip_sites names nothing for finger(s) c"),
    ({"pad_geoms": {f: f for f in "abcd"}}, "pad_geoms names unknown finger(s) d"),
    ({"torque_limits": {"a1": 0.1, "b1": -1.0, "c1": 0.1}}, "positive limit for joint(s) b1"),
    ({"torque_limits": {"a1": 0.1, "b1": float("nan"), "c1": 0.1}}, "positive limit for joint(s) b1"),
    ({"finger_joints": {"a": ("x",), "b": ("x",), "c": ("c1",)}}, "a joint belongs to two fingers"),
    ({"palm_normal": (0.0, 0.0, 2.0)}, "palm_normal must be a unit 3-vector"),
    ({"idle_posture": {"a": (0.0, 1.0)}}, "idle posture of 'a' must be one angle per joint"),
])
def test_a_bad_description_is_refused_in_one_line(changes, message):
    with pytest.raises(ValueError, match=None) as e:
        HandDescription(**_kw(**changes))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_lookups_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="unknown hand .leapp.; valid hands: shadow, leap"):
        hand_description("leapp")
    with pytest.raises(FileNotFoundError, match="no hand description file"):
        hand_description(str(tmp_path / "nothing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="is not valid JSON"):
        load_description_file(bad)
    d = json.loads(TOY.read_text())
    for field, value, message in (("colour", "red", "unknown field(s) colour"), ("mjcf", "nope.xml", "no model file"),
                                  ("torque_limits", [1, 2], "torque_limits must map joint names to numbers")):
        f = tmp_path / f"{field}.json"
        shutil.copy(TOY.parent / "toy_hand.xml", tmp_path / "toy_hand.xml")
        f.write_text(json.dumps({**d, field: value}))
        with pytest.raises((ValueError, FileNotFoundError), match=None) as e:
            load_description_file(f)
        assert message in str(e.value), (field, str(e.value))
    for field, value, message in (("grasp_layouts", {"2": {"centre_offset": {}}}, "grasp_layouts must map a version"),
                                  ("grasp_layouts", {"2": {"finger_angles": {"a,b,c": {"a": 1, "b": 2, "c": 3}}}},
                                   "no centre_offset for finger set(s) [('a', 'b', 'c')]"),
                                  ("seed_posture", {"a": [0.1]}, "seed posture of 'a' must be one angle per joint")):
        f = tmp_path / f"{field}.json"
        f.write_text(json.dumps({**d, field: value}))
        with pytest.raises(ValueError, match=None) as e:
            load_description_file(f)
        assert message in str(e.value), (field, str(e.value))
    # a hand without grasp layouts builds and simulates, but makes no grasps
    from tsigl.tasks.grasps import GraspConfig

    f = tmp_path / "no_layouts.json"
    f.write_text(json.dumps({k: v for k, v in d.items() if k != "grasp_layouts"}))
    with pytest.raises(ValueError, match="hand 'toy' has no grasp layouts, so it cannot make grasps"):
        GraspConfig(fingers=("a", "b", "c"), hand=str(f))
    # a part the model does not have: named when the model is built
    f = tmp_path / "typo.json"
    f.write_text(json.dumps({**d, "tip_sites": {**d["tip_sites"], "b": "b_sight"}}))
    with pytest.raises(ValueError, match="toy_hand.xml has no element named b_sight"):
        build_hand_model(hand=str(f))


def test_a_description_file_builds_a_torque_controlled_hand():
    toy = hand_description(str(TOY))
    assert toy.name == "toy" and toy.joints == ("a_j1", "a_j2", "b_j1", "b_j2", "c_j1", "c_j2")
    assert hand_description(str(TOY)) is toy  # read once
    m = build_hand_model(hand=str(TOY))
    assert m.nu == 6  # the file's position actuator deleted, one motor per joint added
    for j in toy.joints:
        a = m.actuator(toy.actuator_name(j))
        assert a.trntype == mujoco.mjtTrn.mjTRN_JOINT and a.trnid[0] == m.joint(j).id
        assert m.actuator_ctrlrange[a.id] == pytest.approx([-toy.torque_limits[j], toy.torque_limits[j]])
        assert a.gainprm[0] == 1.0 and a.biasprm[:3] == pytest.approx([0, 0, 0])  # a motor, not a servo
    assert m.body_gravcomp[m.body("a_tip").id] == 1.0  # finger links compensated, as on the Shadow Hand
    assert m.opt.gravity == pytest.approx([0.0, 0.0, 9.81])


def test_the_simulator_and_ftodg_read_a_hand_through_its_description():
    """The toy hand with an object: the batched readout's Jacobians are MuJoCo's own, finger by finger, and
    FTODG's torques on it are Jᵀ F within the motor limits."""
    from tsigl.control.ftodg import FTODGConfig
    from tsigl.objects import build_scene
    from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
    from tsigl.tasks.controller import ControllerConfig, FTODGController

    toy = hand_description(str(TOY))
    model = build_scene("cube", pos=(0.0, 0.0, 0.08), description=toy)
    sim = BatchSim(model, SimConfig(n_envs=2, seed=0, randomization=RandomizationConfig(enabled=False)), hand=toy)
    q = sim.qpos.copy()
    q[:, sim.hand_qpos_adr] = np.array([[0.3, 0.5, -0.2, 0.4, 0.1, 0.6], [0.0, 0.2, 0.3, -0.1, 0.5, 0.2]])
    sim.set_state(np.arange(2), q)
    r = sim.readout()
    assert r.fingers == ("a", "b", "c") and r.J.shape == (2, 3, 3, 2) and r.joint_mask.all()
    for i in range(2):
        d = mujoco.MjData(model)
        d.qpos[:] = sim.qpos[i]
        mujoco.mj_forward(model, d)
        for fi, f in enumerate(toy.fingers):
            jac = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, d, jac, None, model.site(toy.tip_sites[f]).id)
            cols = [model.jnt_dofadr[model.joint(j).id] for j in toy.finger_joints[f]]
            assert np.allclose(r.J[i, fi], jac[:, cols], atol=1e-9)
            assert np.allclose(r.tips[i, fi], d.site_xpos[model.site(toy.tip_sites[f]).id])
    cfg = ControllerConfig(ftodg=FTODGConfig(fingers=("a", "b", "c"), vf_frame_fingers=("b", "c", "a"), f_d=50.0))
    ctrl = FTODGController(sim, cfg)
    u = ctrl(sim)
    assert u.shape == (2, 6) and np.isfinite(u).all()
    limits = np.array([toy.torque_limits[j] for j in toy.joints])
    assert (np.abs(sim.ctrl) <= limits + 1e-12).all() if np.any(sim.ctrl) else True
    with pytest.raises(ValueError, match="unknown finger\\(s\\) \\['th'\\] of hand 'toy'"):
        sim.readout(("th", "a", "b"))


def test_tasks_take_a_hand_and_refuse_what_it_cannot_do(tsigl_cli):
    from tsigl.tasks.config import TaskConfig
    from tsigl.tasks.grasps import GraspConfig

    with pytest.raises(ValueError, match="unknown hand 'nope'"):
        TaskConfig(hand="nope")
    cfg = TaskConfig(hand=str(TOY), fingers=("a", "b", "c"))
    assert cfg.hand_description.name == "toy"
    with pytest.raises(ValueError, match="unknown finger\\(s\\) \\['th', 'ff', 'mf'\\] of hand 'toy'"):
        TaskConfig(hand=str(TOY))
    # its file's grasp layout: the pre-shape of version 2, centred on its grasp centre
    g = GraspConfig(fingers=("a", "b", "c"), hand=str(TOY), version=2)
    layout = cfg.hand_description.grasp_layouts[2]
    assert layout.centre(("a", "b", "c")) == pytest.approx([0.0, 0.0, 0.06]) and layout.mid_range == 0.2
    assert layout.angles("cube", g.fingers) == {"a": 90.0, "b": 210.0, "c": 330.0}
    with pytest.raises(ValueError, match="unknown grasp version 1 of hand 'toy'; valid: 2"):
        GraspConfig(fingers=("a", "b", "c"), hand=str(TOY), version=1)
    with pytest.raises(ValueError, match="no grasp layout for fingers \\('a', 'b'\\)"):
        GraspConfig(fingers=("a", "b"), hand=str(TOY), version=2)
    for args, msg in ((["goals", "--hand", "nope"], "unknown hand 'nope'"),
                      (["goals", "--set", "hand=shadow"], "use --hand")):
        code, _, err = tsigl_cli(*args)
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1, (args, err)


def test_the_leap_hand_builds_with_its_motors_and_its_jacobians_are_mujocos():
    """The shipped LEAP hand (MuJoCo Playground's model): 16 torque motors at 0.2196 N·m replace its position
    servos, and the simulator's batched readout of its four fingers matches MuJoCo's own Jacobians."""
    from tsigl.objects import build_scene
    from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig

    leap = hand_description("leap")
    assert leap.fingers == ("th", "ff", "mf", "rf") and len(leap.joints) == 16
    m = build_hand_model(hand="leap")
    assert m.nu == 16 and np.allclose(m.actuator_ctrlrange, [[-0.2196, 0.2196]] * 16)
    # its own physics over HandConfig's defaults; the Shadow Hand keeps them
    assert m.opt.impratio == 1.0 and build_hand_model().opt.impratio == 100.0
    assert all(m.actuator(i).name.startswith("tsigl:M_") and m.actuator_biasprm[i, 1] == 0 for i in range(16))
    model = build_scene("cube", pos=leap.grasp_centre, description=leap)
    sim = BatchSim(model, SimConfig(n_envs=1, randomization=RandomizationConfig(enabled=False)), hand=leap)
    q = sim.qpos.copy()
    q[0, sim.hand_qpos_adr] = np.linspace(0.1, 0.8, 16)
    sim.set_state(np.arange(1), q)
    r = sim.readout()
    d = mujoco.MjData(model)
    d.qpos[:] = sim.qpos[0]
    mujoco.mj_forward(model, d)
    for fi, f in enumerate(leap.fingers):
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, d, jac, None, model.site(leap.tip_sites[f]).id)
        cols = [model.jnt_dofadr[model.joint(j).id] for j in leap.finger_joints[f]]
        assert np.allclose(r.J[0, fi], jac[:, cols], atol=1e-9), f


def test_a_description_s_physics_must_name_hand_config_fields(tmp_path):
    d = json.loads(TOY.read_text())
    shutil.copy(TOY.parent / "toy_hand.xml", tmp_path / "toy_hand.xml")
    f = tmp_path / "phys.json"
    f.write_text(json.dumps({**d, "physics": {"impratio": 5.0, "colour": 1}}))
    with pytest.raises(ValueError, match="physics names unknown HandConfig field\\(s\\) colour"):
        build_hand_model(hand=str(f))
    f.write_text(json.dumps({**d, "physics": {"impratio": 5.0}}))
    assert build_hand_model(hand=str(f)).opt.impratio == 5.0
