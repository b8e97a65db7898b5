"""A trained run is evaluated, rendered and stressed under the task settings it trained with."""

import json
import shutil

import pytest

from tsigl.rl.train import trained_task_settings
from tsigl.tasks.registry import task_config


def _config(task="skill2-reposition", **fields):
    # flat, as runs recorded their settings before the groups: those runs still evaluate as they trained
    tc = json.loads(json.dumps(task_config(task, method="tsigl", n_envs=8, seed=3, objects=("cube",)).flat_dict(),
                               default=list))
    tc.update(fields)
    return {"task": task, "method": "tsigl", "task_config": tc}


def test_only_the_fields_that_differ_from_the_defaults_are_taken():
    assert trained_task_settings(_config(), "skill2-reposition", "tsigl") == {}  # envs, seed, objects: not taken
    got = trained_task_settings(_config(k_max=8000.0, goal_pos_range=[0.002, 0.002, 0.001], stagger_starts=True,
                                        threads=4), "skill2-reposition", "tsigl")
    assert got == {"k_max": 8000.0, "goal_pos_range": (0.002, 0.002, 0.001)}  # training-only and speed left out
    task_config("skill2-reposition", **got)  # the values fit TaskConfig as they are
    assert trained_task_settings(_config(k_max=8000.0), "skill3-reorient", "tsigl") == {}  # another task


def test_evaluate_takes_the_runs_gain_range_and_the_caller_still_wins(tiny_run, tmp_path):
    from tsigl.rl.evaluate import evaluate

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["task_config"]["filter"]["k_max"] = 500.0  # as `tsigl train --set filter.k_max=500` writes it
    (run / "config.json").write_text(json.dumps(cfg))
    kw = dict(objects=("cube",), envs=2, max_steps=3, threads=1)
    res = evaluate(run, **kw)
    assert res["task_settings_of_the_run"] == {"k_max": 500.0}
    mine = evaluate(run, k_max=2000.0, **kw)
    assert "task_settings_of_the_run" not in mine
    assert mine["task_overrides"] == {"k_max": 2000.0}  # the caller's settings are named; the threads are not
    assert "task_overrides" not in res
    assert evaluate(tiny_run, **kw).get("task_settings_of_the_run") is None  # a run at the defaults takes nothing


def test_stress_with_a_run_policy_takes_its_settings(tiny_run, tmp_path):
    from tsigl.experiments.stress import stress

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["task_config"]["filter"]["k_max"] = 500.0
    (run / "config.json").write_text(json.dumps(cfg))
    res = stress(policy=f"run:{run}", objects="cube", envs=2, steps=3, threads=1, forensics=False)
    assert res["task_overrides"]["k_max"] == 500.0
    with pytest.raises(ValueError, match="k_max must be > 0"):
        stress(policy=f"run:{run}", objects="cube", envs=2, steps=3, threads=1, forensics=False, k_max=-1.0)
