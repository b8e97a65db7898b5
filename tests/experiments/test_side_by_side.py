"""``tsigl experiment --parallel N``: runs side by side, each in a process of its own, train what they train one
after another in-process, number for number, through a SIGTERM that stops them at a checkpoint and a resume."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tsigl.experiments.runner import ExperimentConfig, local_layout, plan, run_experiment

from tsigl.rl.train import PPOConfig

TIMING = ("collect_time", "learn_time", "steps_per_s", "resumed", "resumed_episodes")
"""Metrics that differ between a run and its resumed twin: wall times, and the marks of a resume."""
KEYS = ["tsigl-s1", "soft1-s1"]
ITERATIONS = 8
PPO_KW = dict(hidden_dims=(16, 16), save_interval=100)  # no checkpoint but at a stop and at the end
GRID = dict(seeds=(1,), steps=16 * ITERATIONS, envs=8, threads=1, progress=False, methods=("tsigl", "soft1"),
            task_overrides=(("objects", ("cube",)),))
"""Two runs of 8 iterations of 8 envs on the cube, with a tiny network."""
SIDE_BY_SIDE = f"""
import json, sys
from tsigl.experiments.runner import ExperimentConfig, run_experiment
from tsigl.rl.train import PPOConfig
if __name__ == "__main__":
    cfg = ExperimentConfig("ablation-skill2", out=sys.argv[1], parallel=2, ppo=PPOConfig(**{PPO_KW!r}), **{GRID!r})
    try:
        res = run_experiment(cfg)
    except KeyboardInterrupt as e:
        print("interrupted:", e, file=sys.stderr)
        sys.exit(130)
    print(json.dumps({{"trained": res["trained"], "skipped": res["skipped"]}}))
"""
"""The grid run side by side, in a fresh interpreter (its processes are spawned)."""


def _metrics(run_dir):
    return [{k: v for k, v in json.loads(ln).items() if k not in TIMING}
            for ln in (run_dir / "metrics.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def one_after_another(tmp_path_factory):
    out = tmp_path_factory.mktemp("sequential") / "ablation"
    cfg = ExperimentConfig("ablation-skill2", out=str(out), ppo=PPOConfig(**PPO_KW), **GRID)
    assert run_experiment(cfg, log=lambda s: None)["trained"] == KEYS
    return out


def _rows(path) -> int:
    try:
        return len(path.read_text().splitlines())
    except OSError:
        return 0


@pytest.mark.slow
def test_side_by_side_runs_match_the_runs_one_after_another_through_a_sigterm(one_after_another, tmp_path):
    out = tmp_path / "ablation"
    script = tmp_path / "side_by_side.py"
    script.write_text(SIDE_BY_SIDE)
    cmd = [sys.executable, str(script), str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 600  # a guard against a hang, not a timing: a loaded machine takes minutes
    while min(_rows(out / "runs" / k / "metrics.jsonl") for k in KEYS) < 2:  # both runs under way
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert "2 runs side by side, 1 thread(s) each" in stdout
    for k in KEYS:  # each stopped at a checkpoint of its own, short of the end
        run = out / "runs" / k
        assert list(run.glob("model_*.pt")) and not (run / f"model_{ITERATIONS - 1}.pt").exists(), (k, stderr)

    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == {"trained": KEYS, "skipped": []}  # the plan's order
    for k in KEYS:
        rows = (out / "runs" / k / "metrics.jsonl").read_text().splitlines()
        assert _metrics(out / "runs" / k) == _metrics(one_after_another / "runs" / k), k
        assert any(json.loads(ln).get("resumed") for ln in rows), k
    mine, theirs = (json.loads((d / "summary.json").read_text()) for d in (out, one_after_another))
    assert {k: v for k, v in mine.items() if k != "command"} == {k: v for k, v in theirs.items() if k != "command"}


def test_a_run_that_fails_is_raised_and_stops_the_others(tmp_path):
    import multiprocessing as mp

    from tsigl.experiments.plan import TrainJob
    from tsigl.experiments.side_by_side import train_side_by_side

    cfg = ExperimentConfig("ablation-skill2", out=str(tmp_path / "a"), parallel=2, **{**GRID, "progress": True})
    ppo = PPOConfig(**PPO_KW)
    jobs = [TrainJob("long", "skill2-reposition", "tsigl", 1, 16 * 10_000, 8, ppo, tmp_path / "long"),
            TrainJob("bad", "skill2-reposition", "tsigl", 1, 16, 0, ppo, tmp_path / "bad")]  # 0 envs: refused
    logs, ended = [], []
    with pytest.raises(ValueError, match="envs"):
        train_side_by_side(jobs, cfg, logs.append, ended.append, progress_every=0.2)
    assert ended == [] and mp.active_children() == []  # the long run was stopped, and waited for
    assert any(x.startswith("bad failed: ") and "stopping the other runs" in x for x in logs)
    block = next(x for x in logs if x.startswith("runs side by side:")).splitlines()  # progress while they ran
    assert block[1].split()[:4] == ["long", "running", "iteration", "0/10000,"]
    assert block[2].split()[:2] == ["bad", "running"]


def test_the_layout_of_runs_side_by_side(monkeypatch, tmp_path):
    base = dict(GRID, out=str(tmp_path / "a"), threads=None)
    cfg = ExperimentConfig("ablation-skill2", parallel=2, **base)
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert local_layout(cfg, plan(cfg), print).threads == 4  # the cores shared among the runs
    assert local_layout(ExperimentConfig("ablation-skill2", **base), plan(cfg), print).parallel is None
    from tsigl.experiments import runner

    monkeypatch.setattr(runner, "measured_layout", lambda p, log: {"runs": 4, "threads": 2})
    measured = local_layout(ExperimentConfig("ablation-skill2", calibrate=True, **base), plan(cfg), print)
    assert (measured.parallel, measured.threads) == (4, 2)
    given = local_layout(ExperimentConfig("ablation-skill2", calibrate=True, parallel=1, **base), plan(cfg), print)
    assert (given.parallel, given.threads) == (1, None)  # what the user gave is kept
    with pytest.raises(ValueError, match="parallel must be a positive integer"):
        ExperimentConfig("ablation-skill2", parallel=0)


def test_the_estimate_fills_the_lanes():
    from tsigl.experiments.estimate import _lanes_wall

    assert _lanes_wall([3.0, 1.0, 1.0, 1.0], 2) == 3.0  # 3 | 1+1+1
    assert _lanes_wall([1.0, 1.0, 3.0], 2) == 4.0  # 1+3 | 1, in the plan's order
    assert _lanes_wall([2.0, 2.0], 1) == 4.0 and _lanes_wall([], 3) == 0.0


def test_the_cli_refuses_parallel_on_a_cluster(tsigl_cli):
    code, _, err = tsigl_cli("experiment", "ablation-skill2", "--parallel", "2", "--cluster", "ray", "--dry-run")
    assert code == 2 and "--parallel runs on this machine" in err
