"""``tsigl bench train``: both trainers run at their own settings and the figures add up."""

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from tsigl.bench import train as bench
from tsigl.cli import app
from tsigl.rl.threads import torch_threads


def test_bench_train_runs_reference_and_defaults_at_their_own_settings():
    ref = bench.TrainingSettings("ref", task={"physics_dt": 0.002, "noslip_iterations": 10},
                                 ppo={"hidden_dims": (32, 32)}, update_threads=1)
    new = bench.TrainingSettings("new", task={"physics_dt": 0.005, "noslip_iterations": 0}, ppo={"hidden_dims": (16,)})
    r = bench.run(envs=2, iterations=1, threads=1, reference=ref, new=new)
    a, b = r["reference"], r["new"]
    assert (a["physics_dt"], a["substeps"], a["noslip_iterations"], a["hidden_dims"]) == (0.002, 25, 10, [32, 32])
    assert (b["physics_dt"], b["substeps"], b["noslip_iterations"], b["hidden_dims"]) == (0.005, 10, 0, [16])
    for f in (a, b):
        assert f["env_steps_per_iteration"] == 16 * 2
        assert f["env_steps_per_s"] == pytest.approx(32 / (f["collect_s"] + f["update_s"]), rel=0.01)
    assert r["speedup"] == pytest.approx(b["env_steps_per_s"] / a["env_steps_per_s"], rel=0.01)
    # physics steps inside the new trainer's rollouts: 16 control steps x 2 envs x 10 substeps per collection
    assert r["physics_sps_in_training"] == pytest.approx(16 * 2 * 10 / b["collect_s"], rel=0.01)
    assert r["physics_to_rollout"] == pytest.approx(r["physics_sps_in_training"] / r["rollout_sps"], rel=0.01)
    for f in (a, b):
        # one timed iteration: its parts are those of that iteration, and add up to the collection
        assert f["physics_s"] > 0 and f["hook_s"] > 0 and f["other_s"] >= 0
        assert f["physics_s"] + f["hook_s"] + f["other_s"] == pytest.approx(f["collect_s"], abs=2e-4)
        # the paper's skill-2 budget: 40000 control steps per env = 2500 iterations of 16
        assert f["paper_budget_h"] == pytest.approx(2500 * (f["collect_s"] + f["update_s"]) / 3600, rel=0.01)
    # 40000 control steps x 2 envs x 10 physics steps of the new settings at the rollout's rate
    assert r["physics_floor_h"] == pytest.approx(40000 * 2 * 10 / r["rollout_sps"] / 3600, rel=0.01)
    assert a["update_threads"] == 1 and b["update_threads"] == 1  # the default is the simulator's (1) threads


def test_the_simulator_times_its_physics_and_its_hook_apart():
    from tsigl.objects import build_scene
    from tsigl.sim.batch import BatchSim, SimConfig

    sim = BatchSim(build_scene("cube"), SimConfig(n_envs=2, threads=1))
    calls = []

    def hook(s):
        calls.append(1)
        return s.ctrl.copy()

    sim.step(5)
    held = dict(sim.seconds)
    assert held["physics"] > 0 and held["hook"] == 0.0  # no hook set: nothing is charged to it
    sim.control_fn = hook
    sim.step(5)
    assert len(calls) == 5 and sim.seconds["hook"] > 0 and sim.seconds["physics"] > held["physics"]


def test_the_frozen_reference_is_the_settings_of_the_shipped_runs():
    root = Path(__file__).resolve().parents[2] / "reference-results"
    shipped = json.loads(sorted(root.rglob("config.json"))[0].read_text())
    assert bench.REFERENCE.ppo["hidden_dims"] == tuple(shipped["ppo"]["hidden_dims"])
    assert bench.REFERENCE.task["physics_dt"] == shipped["task_config"]["physics_dt"]
    # the shipped runs predate the field: their noslip was the hand model's 10
    assert "noslip_iterations" not in shipped["task_config"] and bench.REFERENCE.task["noslip_iterations"] == 10


def test_bench_train_cli_rejects_bad_input_in_one_line():
    runner = CliRunner()
    for args, msg in ((["--envs", "0"], "--envs must be a positive integer"),
                      (["--iterations", "0"], "--iterations must be a positive integer"),
                      (["--task", "skill1-grasp"], "has no RL gains"),
                      (["--task", "nope"], "unknown task")):
        res = runner.invoke(app, ["bench", "train", *args])
        assert res.exit_code != 0
        assert msg in str(res.exception), (args, res.exception)


def test_torch_threads_sets_and_restores():
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with pytest.raises(ValueError, match="positive integer"):
        with torch_threads(0):
            pass
