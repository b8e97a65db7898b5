"""TaskConfig's settings by concern: six groups, dotted names, and the flat names runs recorded before them."""

import copy
import dataclasses
import json
import pickle
from pathlib import Path

import pytest

from tsigl.overrides import parse_overrides
from tsigl.tasks.config import (
    GROUPS,
    SETTING_GROUPS,
    FilterSettings,
    GoalSettings,
    TaskConfig,
    flatten_settings,
    setting_names,
)
from tsigl.tasks.registry import task_config

#: The flat fields TaskConfig had before the groups, in their order: the names every shipped run recorded
#: and every grasp screen's file name hashes, so that none of them may change
FLAT_FIELDS_BEFORE_THE_GROUPS = (
    "skill fingers hand n_envs seed threads physics_dt noslip_iterations control_dt delta goal_time hold_time "
    "max_successes stagger_starts goal_pos_range goal_rot_max goal_pos_offset grasp_version goal_rot_axis_weights "
    "drop_margin f_d damping joint_stiffness k_max action_filter method use_cbf f_min f_max r_drop band_penalty "
    "cbf_rate friction_mu contact_mu contact_faces contact_floor contact_margin contact_decay contact_torque "
    "goal_ramp_speed grasp_screen objects randomize obs_contacts obs_noise_std obs_latency_max action_noise_std "
    "action_latency_max rew_pos_error rew_rot_error rew_maintain rew_success").split()
#: Fields added since, each of which a screen's file name leaves out at the value every screen of before ran
#: (tests/tasks/test_grasp_versions.py checks the shipped names)
FIELDS_ADDED_SINCE = ["thumb_f_d_scale", "f_d_scale", "task_revision"]


def test_the_groups_hold_every_setting_of_before_once():
    assert set(GROUPS) == {"physics", "controller", "filter", "goals", "noise", "reward"}
    flat = TaskConfig().flat_dict()
    every = FLAT_FIELDS_BEFORE_THE_GROUPS + FIELDS_ADDED_SINCE
    assert sorted(flat) == sorted(every) and len(flat) == len(every)
    assert set(setting_names(dotted=False)) == set(every)
    assert SETTING_GROUPS["k_max"] == "filter" and SETTING_GROUPS["delta"] == "goals"
    assert SETTING_GROUPS["physics_dt"] == "physics" and SETTING_GROUPS["f_d"] == "controller"
    assert SETTING_GROUPS["obs_noise_std"] == "noise" and SETTING_GROUPS["r_drop"] == "reward"
    assert "filter.k_max" in setting_names() and "k_max" not in setting_names()


def test_a_setting_by_dotted_name_by_name_alone_or_by_group_is_the_same_config():
    by_name = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), k_max=8.0, delta=0.2)
    dotted = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), **{"filter.k_max": 8.0, "goals.delta": 0.2})
    grouped = TaskConfig(skill="reorient", fingers=("th", "ff", "mf", "rf"), filter=FilterSettings(k_max=8.0),
                         goals=GoalSettings(delta=0.2))
    assert by_name == dotted == grouped
    assert by_name.filter.k_max == 8.0 == by_name.k_upper and by_name.goals.delta == 0.2
    assert by_name.setting("filter.k_max") == by_name.setting("k_max") == 8.0 and by_name.setting("skill") == "reorient"
    # a setting by name wins over the group it is given with, as dataclasses.replace passes both
    assert TaskConfig(filter=FilterSettings(k_max=3.0), k_max=5.0).filter.k_max == 5.0
    base = task_config("skill2-reposition")
    changed = dataclasses.replace(base, k_max=500.0, **{"goals.hold_time": 1.0})
    assert changed.filter.k_max == 500.0 and changed.goals.hold_time == 1.0 and base.filter.k_max is None
    assert changed.filter.f_min == base.filter.f_min and changed.goals.delta == base.goals.delta
    assert task_config("skill2-reposition", **{"filter.k_max": 700.0}) == task_config("skill2-reposition", k_max=700.0)


def test_recorded_configs_load_grouped_or_flat():
    cfg = task_config("skill2-reposition", method="tsigl-safe", n_envs=4, seed=3, objects=("cube",), k_max=900.0)
    grouped = json.loads(json.dumps(cfg.to_dict(), default=list))
    assert grouped["filter"]["k_max"] == 900.0 and "k_max" not in grouped and grouped["method"] == "tsigl-safe"
    assert TaskConfig.from_dict(grouped) == cfg
    flat = json.loads(json.dumps(cfg.flat_dict(), default=list))
    assert flat["k_max"] == 900.0 and TaskConfig.from_dict(flat) == cfg
    assert flatten_settings(grouped) == flat
    # what Ray and the checkpoints do with a config: pickle and copy it
    assert pickle.loads(pickle.dumps(cfg)) == cfg and copy.deepcopy(cfg) == cfg and hash(copy.copy(cfg)) == hash(cfg)
    # a run shipped before the groups: its recorded flat settings make the same task as today's presets
    shipped = Path(__file__).resolve().parents[2] / "reference-results" / "leap" / "train-s0" / "config.json"
    run = json.loads(shipped.read_text())
    old = TaskConfig.from_dict(run["task_config"])
    assert "k_max" in run["task_config"] and old.filter.k_max == run["task_config"]["k_max"] == 1000.0
    assert old == task_config(run["task"], method=run["method"], hand="leap", n_envs=run["envs"], seed=run["seed"],
                              threads=old.threads)


def test_bad_names_and_values_are_one_line_errors():
    with pytest.raises(AttributeError, match="it is filter.k_max"):
        _ = TaskConfig().k_max  # a flat name of before says where the setting went
    with pytest.raises(TypeError, match="unknown task setting 'goals.k_max'"):
        TaskConfig(**{"goals.k_max": 1.0})
    with pytest.raises(TypeError, match="unknown task setting 'kmax'"):
        TaskConfig(kmax=1.0)
    with pytest.raises(TypeError, match="given twice"):
        TaskConfig(**{"k_max": 1.0, "filter.k_max": 2.0})
    with pytest.raises(ValueError, match="given twice"):
        flatten_settings({"filter": {"k_max": 1.0}, "k_max": 2.0})
    with pytest.raises(ValueError, match="unknown task setting"):
        task_config("skill2-reposition", **{"reward.delta": 1.0})
    with pytest.raises(ValueError, match="k_max must be > 0"):
        TaskConfig(k_max=-1.0)
    with pytest.raises(ValueError, match="hold_time 5.0 s exceeds goal_time 4.0 s"):
        TaskConfig(hold_time=5.0)
    with pytest.raises(ValueError, match="rew_success must be a finite number"):
        TaskConfig(rew_success=float("nan"))
    with pytest.raises(TypeError, match="filter must be a FilterSettings"):
        TaskConfig(filter=GoalSettings())
    with pytest.raises(dataclasses.FrozenInstanceError):
        TaskConfig().filter.k_max = 1.0  # type: ignore[misc]


def test_set_takes_dotted_names_and_names_alone():
    got = parse_overrides(TaskConfig, ["filter.k_max=500", "goal_pos_range=0.01,0.01,0.005", "contact_torque=none"],
                          "task")
    assert got == {"k_max": 500.0, "goal_pos_range": (0.01, 0.01, 0.005), "contact_torque": None}
    for pairs, msg in ((["goals.k_max=1"], "unknown task setting 'goals.k_max'"),
                       (["k_max=1", "filter.k_max=2"], "given twice"),
                       (["filter.k_max=abc"], "bad value 'abc' for task setting filter.k_max"),
                       (["seed=1"], "cannot be overridden here: no")):
        with pytest.raises(ValueError, match=msg):
            parse_overrides(TaskConfig, pairs, "task", {"seed": "no"})


def test_the_cli_takes_a_dotted_setting(tsigl_cli):
    args = ["goals", "--task", "skill2-reposition", "--json", "--draws", "2000"]
    runs = [tsigl_cli(*args, "--set", "goals.goal_pos_range=0.02,0.02,0.02"),
            tsigl_cli(*args, "--set", "goal_pos_range=0.02,0.02,0.02"), tsigl_cli(*args)]
    assert [code for code, _, _ in runs] == [0, 0, 0], runs
    dotted, alone, default = (json.loads(out) for _, out, _ in runs)
    assert dotted == alone
    # twice the default range's half-widths: consecutive goals lie about twice as far apart
    ratio = dotted["median_step"] / default["median_step"]
    assert 0.02 / 0.0095 * 0.9 < ratio < 0.02 / 0.0095 * 1.1
    code, out, err = tsigl_cli(*args, "--set", "filter.delta=0.1")
    assert code == 2 and out == "" and err.startswith("error: unknown task setting 'filter.delta'")
    assert err.count("\n") == 1 and "goals.delta" in err


def test_f_d_per_finger_reaches_the_controller_and_survives_a_config_file():
    """The paper's f_d,i: one value per finger weighs the virtual frame (eq. 1) and scales each finger's
    stable-grasp force (eq. 2); a run's config.json holds it as a list and loads it back as the same config."""
    import numpy as np

    from tsigl.control.ftodg import ftodg_terms
    from tsigl.tasks.registry import make_task

    assert parse_overrides(TaskConfig, ["f_d=1600,400,400"], "task") == {"f_d": (1600.0, 400.0, 400.0)}
    cfg = task_config("skill2-reposition", f_d=(1600, 400, 400), n_envs=2, objects=("cube",), threads=1)
    assert TaskConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    t = make_task("skill2-reposition", config=cfg)
    try:
        t.reset()
        state = t.controller.hand_state()
        terms = ftodg_terms(state, cfg.ftodg)
        tips = state.tips  # (N, 3 fingers, 3), th first
        w = np.array([1600.0, 400.0, 400.0])
        np.testing.assert_allclose(terms.x_vf, np.einsum("f,nfk->nk", w, tips) / w.sum(), atol=1e-12)
        f = terms.f_stable
        np.testing.assert_allclose(f[:, 0], 1600.0 * (terms.x_vf - tips[:, 0]), atol=1e-9)
        np.testing.assert_allclose(f[:, 1], 400.0 * (terms.x_vf - tips[:, 1]), atol=1e-9)
        np.testing.assert_allclose(f.sum(axis=1), 0.0, atol=1e-9)  # the grasp forces balance
    finally:
        t.close()
    with pytest.raises(ValueError, match="f_d has 2 values for the 3 fingers th, ff, mf"):
        task_config("skill2-reposition", f_d=(800, 400))
    for bad in ((0, 400, 400), (float("nan"), 1, 1), ()):
        with pytest.raises(ValueError, match="f_d must be > 0"):
            task_config("skill2-reposition", f_d=bad)
