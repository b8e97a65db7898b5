"""A method's per-skill fields and its revision: the thumb's f_d scale reaches FTODG as the per-finger f_d it
stands for, a method can set a field in one skill only, and runs of an older definition keep theirs."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tsigl.tasks import methods as M
from tsigl.tasks.config import flatten_settings
from tsigl.tasks.registry import task_config


def test_the_thumb_scale_multiplies_the_thumbs_f_d_alone():
    cfg = task_config("skill2-reposition", thumb_f_d_scale=3.0)
    assert cfg.ftodg.f_d == (1200.0, 400.0, 400.0)  # th first: 3 x 400
    per = task_config("skill3-reorient", f_d=(500.0, 300.0, 200.0, 100.0), thumb_f_d_scale=2.0)
    assert per.ftodg.f_d == (1000.0, 300.0, 200.0, 100.0)
    assert task_config("skill2-reposition").ftodg.f_d == 400.0  # 1: the paper's single f_d, untouched
    # the scale is the per-finger f_d it stands for: the same VF weights, so the same virtual frame
    same = task_config("skill2-reposition", f_d=(1200.0, 400.0, 400.0))
    assert np.array_equal(cfg.ftodg.f_d_array, same.ftodg.f_d_array)
    tips = np.array([[0.0, 0.0, 0.0], [0.06, 0.01, 0.0], [0.06, -0.01, 0.0]])
    vf = (cfg.ftodg.f_d_array[:, None] * tips).sum(0) / cfg.ftodg.f_d_array.sum()
    assert vf[0] == pytest.approx(0.024)  # (1200 x 0 + 400 x 0.06 x 2) / 2000: the VF moved to the thumb


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True])
def test_an_impossible_thumb_scale_is_refused(bad):
    with pytest.raises(ValueError, match="thumb_f_d_scale must be > 0"):
        task_config("skill2-reposition", thumb_f_d_scale=bad)


def test_a_method_sets_a_field_in_one_skill_only(monkeypatch):
    rec = dataclasses.replace(M.METHOD_RECORDS["tsigl"], skill_fields={"reposition": {"thumb_f_d_scale": 2.0}})
    monkeypatch.setitem(M.METHOD_RECORDS, "tsigl", rec)
    assert task_config("skill2-reposition", method="tsigl").ftodg.f_d == (800.0, 400.0, 400.0)
    assert task_config("skill3-reorient", method="tsigl").ftodg.f_d == 400.0
    # switching to another method takes the field back to that method's value
    cfg = M.with_method(task_config("skill2-reposition", method="tsigl"), "soft1")
    assert cfg.controller.thumb_f_d_scale == 1.0
    assert M.method_fields("tsigl", "reposition")["thumb_f_d_scale"] == 2.0
    # ...and without its per-skill fields (the grasp screen's task) the method's fields for every skill alone
    plain = M.with_method(task_config("skill2-reposition", method="soft1"), "tsigl", per_skill=False)
    assert plain.controller.thumb_f_d_scale == 1.0 and plain.method == "tsigl"
    assert M.method_fields("tsigl", "reorient")["thumb_f_d_scale"] == 1.0


def test_every_method_names_its_revision_and_an_unknown_one_is_refused():
    assert all(isinstance(M.method_revision(m), int) and M.method_revision(m) >= 1 for m in M.METHODS)
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        M.method_revision("nope")


def test_a_run_recorded_before_the_thumb_scale_keeps_the_paper_thumb(monkeypatch):
    from tsigl.rl.train import task_settings_diff, trained_task_settings

    old = json.loads(json.dumps(task_config("skill2-reposition", method="tsigl").flat_dict(), default=list))
    del old["thumb_f_d_scale"]  # written before the field existed
    config = {"task": "skill2-reposition", "method": "tsigl", "task_config": old}
    assert trained_task_settings(config, "skill2-reposition", "tsigl") == {}
    # once the method sets a heavier thumb, the old run evaluates with the thumb it trained with...
    rec = dataclasses.replace(M.METHOD_RECORDS["tsigl"], skill_fields={"reposition": {"thumb_f_d_scale": 3.0}})
    monkeypatch.setitem(M.METHOD_RECORDS, "tsigl", rec)
    assert trained_task_settings(config, "skill2-reposition", "tsigl") == {"thumb_f_d_scale": 1.0}
    # ...and will not resume under the new definition
    assert task_settings_diff(config, task_config("skill2-reposition", method="tsigl")) == [
        "thumb_f_d_scale 1.0 -> 3.0"]


def test_a_stress_result_names_a_later_revision_and_its_folder_refuses_another(monkeypatch, tmp_path):
    from tsigl.experiments.stress import stress

    kw = dict(task="skill2-reposition", method="tsigl", policy="kmax", objects="cube", envs=2, steps=3, threads=1,
              forensics=False, progress=False)
    assert "method_revision" not in stress(out=tmp_path / "r1", **kw)  # revision 1: as written before revisions
    monkeypatch.setitem(M.METHOD_RECORDS, "tsigl", dataclasses.replace(M.METHOD_RECORDS["tsigl"], revision=2))
    assert stress(out=tmp_path / "r2", **kw)["method_revision"] == 2
    with pytest.raises(ValueError, match="method_revision"):
        stress(out=tmp_path / "r1", resume=True, **kw)


def test_the_grasp_scale_multiplies_every_fingers_f_d_before_the_thumbs():
    assert task_config("skill3-reorient", f_d_scale=0.75).ftodg.f_d == 300.0  # one f_d stays one f_d
    per = task_config("skill3-reorient", f_d=(500.0, 300.0, 200.0, 100.0), f_d_scale=0.5, thumb_f_d_scale=2.0)
    assert per.ftodg.f_d == (500.0, 150.0, 100.0, 50.0)  # th: 500 x 0.5 x 2
    assert task_config("skill2-reposition", f_d_scale=2.0, thumb_f_d_scale=3.0).ftodg.f_d == (2400.0, 800.0, 800.0)
    with pytest.raises(ValueError, match="f_d_scale must be > 0"):
        task_config("skill3-reorient", f_d_scale=math.nan)


def test_tsigl_safe_revision_3_sets_a_heavier_thumb_in_skill_2_and_a_lighter_grasp_in_skill_3():
    assert M.method_revision("tsigl-safe") == 3 and M.method_revision("tsigl") == 1
    assert task_config("skill2-reposition", method="tsigl-safe").ftodg.f_d == (1200.0, 400.0, 400.0)
    assert task_config("skill3-reorient", method="tsigl-safe").ftodg.f_d == 300.0
    assert task_config("skill2-reposition", method="tsigl").ftodg.f_d == 400.0  # the paper's method unchanged
    assert task_config("skill3-reorient", method="tsigl").ftodg.f_d == 400.0
    # switching back to the paper's method resets both scales
    back = M.with_method(task_config("skill3-reorient", method="tsigl-safe"), "tsigl")
    assert back.controller.f_d_scale == 1.0 and back.ftodg.f_d == 400.0
    # measured on the Shadow Hand only: the LEAP hand keeps revision 1's f_d in both skills
    for task in ("skill2-reposition", "skill3-reorient"):
        leap = task_config(task, method="tsigl-safe", hand="leap").controller
        assert (leap.thumb_f_d_scale, leap.f_d_scale) == (1.0, 1.0)


def test_the_shipped_revision_3_stress_ran_the_controller_main_runs():
    """The candidate's stress ran f_d 300 set directly; revision 3 sets it as f_d 400 x 0.75: the same FTODG."""
    root = Path(__file__).resolve().parents[2] / "reference-results" / "stress-1e6-v2-r3"
    result = json.loads((root / "skill3-reorient-tsigl-safe-kmax" / "result.json").read_text())
    assert result["method_revision"] == 3
    f_d = flatten_settings(result["task_config"])["f_d"]
    assert f_d == 300.0  # the candidate set it directly
    ran = task_config("skill3-reorient", method="tsigl-safe", f_d=f_d, f_d_scale=1.0)
    assert ran.ftodg == task_config("skill3-reorient", method="tsigl-safe").ftodg


def test_a_resumed_run_stays_the_revision_it_started_as(monkeypatch, tmp_path):
    from tsigl.rl.train import PPOConfig, train

    kw = dict(task="skill2-reposition", method="tsigl", envs=2, steps=32, seed=0, out=tmp_path / "run",
              ppo=PPOConfig(hidden_dims=(8,), save_interval=1), progress=False, threads=1)
    train(max_iterations=1, **kw)
    # a later revision that changes skill 3 alone: the skill-2 run's settings are the same, so it resumes...
    rec = dataclasses.replace(M.METHOD_RECORDS["tsigl"], skill_fields={"reorient": {"f_d_scale": 0.5}}, revision=2)
    monkeypatch.setitem(M.METHOD_RECORDS, "tsigl", rec)
    assert train(resume=True, **kw)["iteration"] == 1
    # ...and still says which definition it trained under
    assert json.loads((tmp_path / "run" / "config.json").read_text())["method_revision"] == 1
    # a new run is the new revision
    kw["out"] = tmp_path / "new"
    train(max_iterations=1, **kw)
    assert json.loads((tmp_path / "new" / "config.json").read_text())["method_revision"] == 2
