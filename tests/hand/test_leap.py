"""The LEAP hand's grasps and tasks: its packaged three-finger grasps hold every catalog object in its
own model, the screen and the recorded grasp files are the LEAP hand's, and what it cannot do is refused."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tsigl.hand.hands import HANDS_DIR, SHADOW, hand_description
from tsigl.objects import ALL_OBJECTS
from tsigl.tasks.grasps import PACKAGED_DIR, GraspConfig, grasp_file, load_or_make_grasps

TRIPOD = ("th", "ff", "mf")


@pytest.mark.parametrize("obj", ALL_OBJECTS)
def test_every_catalog_object_has_packaged_leap_grasps_that_hold_it(obj):
    """Each packaged grasp, in the LEAP hand's model: the three pads touch the object, nothing of the
    hand is more than 1 mm inside it, and a second of FTODG under gravity moves it less than 12 mm
    (the generator's own acceptance, checked again on what ships)."""
    from tsigl.control.ftodg import FTODGConfig
    from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
    from tsigl.tasks.controller import ControllerConfig, FTODGController
    from tsigl.tasks.grasps import contact_report, hold_test

    name = grasp_file(obj, TRIPOD, description="leap")
    assert name.startswith(f"leap-{obj}-th-ff-mf-") and (PACKAGED_DIR / name).is_file()
    gs = load_or_make_grasps(obj, TRIPOD, description="leap")
    assert gs.hand == "leap" and len(gs) >= 4
    models = gs.models()
    sim = BatchSim(models, SimConfig(n_envs=len(gs), randomization=RandomizationConfig(enabled=False)), hand="leap")
    assert gs.qpos.shape[1] == sim.models[0].nq == 16 + 7
    sim.set_state(np.arange(len(gs)), gs.qpos)
    sim.set_spring_reference(np.arange(len(gs)), gs.spring_ref)
    for i in range(len(gs)):
        touching, deepest = contact_report(sim, i, TRIPOD)
        assert touching == set(TRIPOD) and deepest <= 1e-3, (i, touching, deepest)
    ctrl = FTODGController(sim, ControllerConfig(ftodg=FTODGConfig(fingers=TRIPOD, f_d=200.0)))
    moved = hold_test(sim, ctrl, 1.0)
    sim.close()
    assert (moved < 0.012).all(), moved


def test_the_leap_layout_turns_the_objects_to_its_thumb_and_names_its_files():
    leap = hand_description("leap")
    layout = leap.grasp_layouts[2]
    # the LEAP thumb approaches from 180 degrees, the Shadow Hand's from 90: the objects turn by the difference
    assert layout.finger_angles[TRIPOD]["th"] - SHADOW.grasp_layouts[2].finger_angles[TRIPOD]["th"] == layout.object_yaw
    assert layout.digest(TRIPOD)[-1] == 90.0 and SHADOW.grasp_layouts[2].digest(TRIPOD)[-1] != 90.0
    assert grasp_file("cube", TRIPOD, description="leap") != grasp_file("cube", TRIPOD)
    with pytest.raises(ValueError, match="no grasp layout for fingers \\('th', 'ff', 'mf', 'rf'\\)"):
        GraspConfig(fingers=("th", "ff", "mf", "rf"), hand="leap")
    with pytest.raises(ValueError, match="unknown grasp version 1 of hand 'leap'; valid: 2"):
        GraspConfig(hand="leap", version=1)


def test_an_edited_hand_file_gets_new_grasps(tmp_path):
    """A hand from files hashes them into its grasp files: an edited model or description makes new ones."""
    src = HANDS_DIR / "leap"
    for f in ("leap.json", "leap_rh.xml"):
        shutil.copy(src / f, tmp_path / f)
    before = grasp_file("cube", TRIPOD, description=str(tmp_path / "leap.json"))
    assert before == grasp_file("cube", TRIPOD, description="leap")  # the same files: the same grasps
    xml = tmp_path / "leap_rh.xml"
    xml.write_text(xml.read_text().replace("<mujoco", "<mujoco ", 1))
    assert grasp_file("cube", TRIPOD, description=str(tmp_path / "leap.json")) != before
    d = json.loads((src / "leap.json").read_text())
    shutil.copy(src / "leap_rh.xml", xml)
    # its task settings are the screen's business (the screen's file hashes them), not the grasps'
    d["task_settings"]["reposition"]["f_max"] = 5.0
    (tmp_path / "leap.json").write_text(json.dumps(d))
    assert grasp_file("cube", TRIPOD, description=str(tmp_path / "leap.json")) == before
    d["physics"] = {"impratio": 2.0}
    (tmp_path / "leap.json").write_text(json.dumps(d))
    assert grasp_file("cube", TRIPOD, description=str(tmp_path / "leap.json")) != before


def test_the_grasp_screen_and_the_recorded_grasp_files_are_the_hand_s():
    from tsigl.rl.train import grasp_files
    from tsigl.tasks.config import TaskConfig
    from tsigl.tasks.grasp_screen import screen_file

    leap = screen_file("cube", TRIPOD, hand="leap")
    assert leap.startswith("screen-" + grasp_file("cube", TRIPOD, description="leap").removesuffix(".npz"))
    assert screen_file("cube", TRIPOD) == "screen-cube-th-ff-mf-c4374f4f26-9e979e0f95.json"  # the Shadow Hand's, as shipped
    for screen in (False, True):
        files = grasp_files(TaskConfig(hand="leap", objects=("cube",), grasp_screen=screen))
        assert files["cube"].startswith("screen-leap-cube-" if screen else "leap-cube-"), files


def test_the_leap_hand_sets_its_own_forces_and_gains_and_the_user_s_win(tmp_path):
    """The presets' forces and gains are the Shadow Hand's; the LEAP hand's motors (0.2196 N·m, a quarter
    of the Shadow Hand's weakest) set their own, and a setting the user gives still wins."""
    from tsigl.tasks.config import with_hand
    from tsigl.tasks.registry import task_config

    shadow = task_config("skill2-reposition")
    leap = task_config("skill2-reposition", hand="leap")
    assert (leap.filter.f_min, leap.filter.f_max, leap.controller.f_d, leap.k_upper,
            leap.controller.joint_stiffness) == (1.0, 6.0, 100.0, 1000.0, 0.06)
    assert leap.goals.goal_pos_range == (0.005, 0.005, 0.005) and leap.cbf.k_max == 1000.0
    assert (shadow.filter.f_min, shadow.filter.f_max, shadow.k_upper) == (4.0, 25.0, 2000.0)
    assert task_config("skill2-reposition", hand="leap", f_max=5.0).filter.f_max == 5.0
    safe = task_config("skill2-reposition", method="tsigl-safe", hand="leap")
    # tsigl-safe's torque rows, for this hand's motors; the paper's method has no contact rows to hold them
    assert safe.filter.contact_mu is not None and safe.filter.contact_torque == 0.9 and safe.filter.f_max == 6.0
    assert task_config("skill2-reposition", method="tsigl", hand="leap").filter.contact_torque is None
    assert task_config("skill2-reposition", method="tsigl-safe").filter.contact_torque is None
    assert with_hand(shadow, "shadow") == shadow
    d = json.loads((HANDS_DIR / "leap" / "leap.json").read_text())
    shutil.copy(HANDS_DIR / "leap" / "leap_rh.xml", tmp_path / "leap_rh.xml")
    for field, settings, msg in (
            ("task_settings", {"reposition": {"f_mni": 1.0}}, "unknown task setting\\(s\\) f_mni"),
            ("task_settings", {"reposition": {"hand": "shadow"}}, "unknown task setting\\(s\\) hand"),
            ("task_settings", {"regrasp": {}}, "regrasp, not one of grasp, reorient, reposition"),
            ("method_settings", {"tsigl-sfae": {}}, "tsigl-sfae, not one of"),
            ("method_settings", {"tsigl-safe": {"contact_torq": 0.9}}, "unknown task setting\\(s\\) contact_torq")):
        f = tmp_path / f"bad{len(msg)}.json"
        f.write_text(json.dumps({**d, field: settings}))
        with pytest.raises(ValueError, match=f"hand 'leap': its {field} name {msg}"):
            task_config("skill2-reposition", hand=str(f))


def test_a_leap_stress_run_records_the_hand_s_settings(tmp_path):
    """The LEAP hand's settings come from its description, not from the command's overrides: the stress
    result records the task config it ran, and its resume settings the hand's settings."""
    from tsigl.experiments.stress import stress

    res = stress("skill2-reposition", method="tsigl-safe", policy="kmax", objects="cube", envs=2, steps=3, seed=1,
                 threads=1, out=str(tmp_path / "st"), progress=False, hand="leap")
    recorded = res["task_config"]["filter"]  # the stress records the task config it ran, by group
    assert res["hand"] == "leap" and recorded["f_max"] == 6.0 and recorded["k_max"] == 1000.0
    assert res["total"]["env_steps"] == 6
    settings = json.loads((tmp_path / "st" / "settings.json").read_text())["settings"]
    assert settings["hand_settings"]["f_max"] == 6.0 and settings["task_overrides"] == {"hand": "leap"}
    # and its settings for the method: tsigl-safe's torque rows
    assert settings["hand_settings"]["contact_torque"] == 0.9 == res["task_config"]["filter"]["contact_torque"]
    again = stress("skill2-reposition", method="tsigl-safe", policy="kmax", objects="cube", envs=2, steps=3, seed=1,
                   threads=1, out=str(tmp_path / "st"), progress=False, resume=True, hand="leap")
    # the same settings, so the finished object is read back (a changed one would be refused)
    assert (again["total"]["env_steps"], again["total"]["drops"]) == (6, res["total"]["drops"])


def test_what_to_try_offers_only_the_finger_sets_the_task_s_hand_has():
    from tsigl.tasks.config import TaskConfig
    from tsigl.tasks.grasp_screen import what_to_try

    assert "--set fingers=th,ff,mf,rf" in what_to_try("cube", TRIPOD, task=TaskConfig())
    leap = what_to_try("cube", TRIPOD, task=TaskConfig(hand="leap"))
    assert "--set fingers" not in leap and "grasp_screen=false" in leap
