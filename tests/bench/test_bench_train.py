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
        assert f["paper_budget_h"] == pytest.approx(2500 * (f["collect_s"] + f["update_s"]) / 3600, rel=0.01, abs=5e-4)
    # 40000 control steps x 2 envs x 10 physics steps of the new settings at the rollout's rate
    assert r["physics_floor_h"] == pytest.approx(40000 * 2 * 10 / r["rollout_sps"] / 3600, rel=0.01, abs=5e-4)  # 3 decimals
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


def test_layouts_time_every_way_to_share_the_cores():
    from tests.bench._layout_worker import worker

    r = bench.layouts(envs=2, iterations=1, cores=2, worker=worker)
    rows = r["layouts"]
    assert [(x["runs"], x["threads"]) for x in rows] == [(1, 2), (2, 1)]
    for x in rows:  # 1 iteration of 16 control steps x 2 envs per run, over the slowest run's wall time
        assert x["env_steps_per_s"] == pytest.approx(x["runs"] * 32 / x["wall_s"], rel=0.05)
    assert rows[0]["wall_s"] == pytest.approx(0.4, abs=0.1) and rows[1]["wall_s"] == pytest.approx(0.3, abs=0.1)
    # two runs of 0.3 s on one thread each against one of 0.4 s on two: 2 x 0.4 / 0.3 = 2.67
    assert r["best"] == {"runs": 2, "threads": 1} and rows[1]["relative"] == pytest.approx(2.67, rel=0.2)


def test_a_dying_layout_trainer_is_an_error_not_a_hang():
    from tests.bench._layout_worker import dies

    with pytest.raises(RuntimeError, match="exit code 3"):
        bench.layouts(envs=2, iterations=1, cores=2, worker=dies)


def test_layouts_reject_bad_input():
    for kw, msg in (({"cores": 0}, "cores must be a positive integer"), ({"envs": 0}, "envs must be"),
                    ({"task": "skill1-grasp"}, "has no RL gains")):
        with pytest.raises(ValueError, match=msg):
            bench.layouts(**kw)


def test_calibrate_takes_the_measured_best_layout(monkeypatch):
    from types import SimpleNamespace

    from tsigl.experiments import estimate

    calls = []

    def fake_layouts(task, envs, iterations):
        calls.append((task, envs, iterations))
        return {"layouts": [{"runs": 1, "threads": 2, "env_steps_per_s": 500.0},
                            {"runs": 2, "threads": 1, "env_steps_per_s": 640.0}], "best": {"runs": 2, "threads": 1}}

    monkeypatch.setattr(bench, "layouts", fake_layouts)
    job = SimpleNamespace(task="skill3-reorient", envs=8, reused=False)
    logs = []
    assert estimate.measured_layout(SimpleNamespace(runs=[SimpleNamespace(task="x", envs=1, reused=True), job]),
                                    logs.append) == {"runs": 2, "threads": 1}
    assert calls == [("skill3-reorient", 8, 2)]  # the first run still to train
    assert logs == ["layouts: 1 run(s) x 2 thread(s) 500 env-steps/s, 2 run(s) x 1 thread(s) 640 env-steps/s; "
                    "best: 2 side by side, 1 thread(s) each"]
    assert estimate.measured_layout(SimpleNamespace(runs=[SimpleNamespace(task="x", envs=1, reused=True)])) is None
