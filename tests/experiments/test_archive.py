"""``tsigl archive``: the compact copy keeps what the results need, drops the rest, and still works as a folder."""

import json
import shutil
import subprocess
import sys

import pytest
import torch

from tsigl.experiments.archive import archive_experiment, archive_run
from tests.experiments.test_runner import TINY_PPO, _tiny
from tsigl.experiments.runner import run_experiment
from tsigl.jsonio import read_jsonl
from tsigl.rl.train import load_policy, policy_digest, train
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task, task_config

SETTINGS = dict(envs=8, steps=32, ppo=TINY_PPO, progress=False, threads=2, objects=("cube",))


def _env():
    return TsiglVecEnv(make_task("skill2-reposition", config=task_config("skill2-reposition", n_envs=2,
                                                                         objects=("cube",), threads=2)))


def _actions(run_dir, env, obs):
    with torch.no_grad():
        return load_policy(run_dir, env)(obs)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory, tiny_run):
    out = tmp_path_factory.mktemp("exp") / "ablation-skill2"
    # the session's tiny run has this experiment's settings: the experiment finds it finished and writes the
    # tables from it, as from a run it trained
    shutil.copytree(tiny_run, out / "runs" / "tsigl-s1")
    assert run_experiment(_tiny(out), log=lambda s: None)["skipped"] == ["tsigl-s1"]
    # an unfinished run beside it: 1 of 2 iterations
    train("skill2-reposition", "soft1", seed=1, out=out / "runs" / "soft1-s1", max_iterations=1, **SETTINGS)
    return out


def test_archive_keeps_the_policy_and_the_data_and_drops_the_rest(experiment, tmp_path):
    src, dst = experiment, tmp_path / "arch"
    res = archive_experiment(src, dst)
    assert res["runs"] == ["tsigl-s1"] and res["left_out"] == ["soft1-s1 (unfinished)"]
    assert 0 < res["bytes"] < res["source_bytes"]
    run = dst / "runs" / "tsigl-s1"
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.jsonl", "model_1.pt", "run_summary.json"]
    assert not (dst / "runs" / "soft1-s1").exists()
    for f in ("meta.json", "summary.json", "table.md", "learning_curves.png", "data/runs/tsigl-s1.csv"):
        assert (dst / f).read_bytes() == (src / f).read_bytes(), f
    assert (run / "metrics.jsonl").read_bytes() == (src / "runs/tsigl-s1/metrics.jsonl").read_bytes()
    kept = torch.load(run / "model_1.pt", weights_only=False)
    assert set(kept) == {"actor_state_dict", "iter", "policy_only", "infos"} and "env_state" not in kept["infos"]
    full = src / "runs/tsigl-s1/model_1.pt"
    assert (run / "model_1.pt").stat().st_size < full.stat().st_size / 3
    rec = json.loads((dst / "archive.json").read_text())
    assert rec["runs"]["tsigl-s1"]["policy_sha256"] == policy_digest(full)

    # the archived policy acts exactly as the original, on the env's own observations
    env = _env()
    obs = env.get_observations()
    for o in (obs, obs.apply(torch.randn_like)):
        assert torch.equal(_actions(run, env, o), _actions(src / "runs/tsigl-s1", env, o))

    # still an experiment folder: the command finds the run finished, trains nothing, gives the same row
    res2 = run_experiment(_tiny(dst), log=lambda s: None)
    assert res2["trained"] == [] and res2["skipped"] == ["tsigl-s1"]
    row = [ln for ln in (dst / "table.md").read_text().splitlines() if ln.startswith("| TSIGL")]
    assert row and row == [ln for ln in (src / "table.md").read_text().splitlines() if ln.startswith("| TSIGL")]

    # it cannot be resumed, and says why
    with pytest.raises(ValueError, match="holds only the policy"):
        train("skill2-reposition", "tsigl", seed=1, out=run, resume=True, **{**SETTINGS, "steps": 64})


def test_archive_refuses_what_would_lose_or_mix_results(experiment, tmp_path):
    dst = tmp_path / "arch"
    with pytest.raises(FileNotFoundError, match="no experiment folder at"):
        archive_experiment(tmp_path / "nope", dst)
    with pytest.raises(FileNotFoundError, match="is not an experiment folder"):
        archive_experiment(experiment / "runs", dst)
    started = tmp_path / "started"  # a first call still running: no table yet
    started.mkdir()
    (started / "meta.json").write_text(json.dumps({"experiment": "ablation-skill2", "status": "running"}))
    with pytest.raises(FileNotFoundError, match="no summary.json, table.md: .* pass --partial or --curves"):
        archive_experiment(started, dst)
    with pytest.raises(ValueError, match="is the experiment folder itself"):
        archive_experiment(experiment, experiment)
    archive_experiment(experiment, dst)
    with pytest.raises(FileExistsError, match="pass --replace"):
        archive_experiment(experiment, dst)
    # an archive holding a finished run the source lacks is not replaced
    (dst / "runs" / "tsigl-s1").rename(dst / "runs" / "tsigl-s9")
    cfg = json.loads((dst / "runs" / "tsigl-s9" / "config.json").read_text())
    (dst / "runs" / "tsigl-s9" / "config.json").write_text(json.dumps({**cfg, "seed": 9}))
    with pytest.raises(ValueError, match="holds finished runs that .* lacks: tsigl-s9"):
        archive_experiment(experiment, dst, replace=True)
    (dst / "runs" / "tsigl-s9").rename(dst / "runs" / "tsigl-s1")
    assert archive_experiment(experiment, dst, replace=True)["runs"] == ["tsigl-s1"]
    # a partial archive holds the unfinished run; replacing it with a complete-runs-only one would drop it
    assert archive_experiment(experiment, dst, replace=True, partial=True)["unfinished"] == ["soft1-s1"]
    with pytest.raises(ValueError, match="unfinished runs that this archive would drop or set back: soft1-s1"):
        archive_experiment(experiment, dst, replace=True)
    # the CLI: one line, no traceback
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "archive", str(experiment), "--out", str(dst)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"error: {dst} exists; pass --replace to replace it with a fresh archive of {experiment}"


def test_a_partial_archive_resumes_where_the_run_stopped(experiment, tmp_path):
    dst = tmp_path / "arch"
    res = archive_experiment(experiment, dst, partial=True)
    assert res["unfinished"] == ["soft1-s1"] and res["left_out"] == []
    run = dst / "runs" / "soft1-s1"
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.jsonl", "model_0.pt"]
    assert (run / "model_0.pt").read_bytes() == (experiment / "runs/soft1-s1/model_0.pt").read_bytes()
    assert json.loads((dst / "archive.json").read_text())["unfinished"]["soft1-s1"]["iterations_done"] == 1
    out = run_experiment(_tiny(dst, methods=("soft1",)), log=lambda s: None)
    assert out["trained"] == ["soft1-s1"]
    # the resumed run is the uninterrupted one, number for number
    whole = tmp_path / "whole"
    train("skill2-reposition", "soft1", seed=1, out=whole, **SETTINGS)
    timing = {"collect_time", "learn_time", "steps_per_s", "resumed", "resumed_episodes"}
    got, ref = read_jsonl(run / "metrics.jsonl"), read_jsonl(whole / "metrics.jsonl")
    assert [r["iteration"] for r in got] == [0, 1] and got[1]["resumed_episodes"] == "restored"
    for a, b in zip(got, ref, strict=True):
        assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}


def test_a_curves_archive_keeps_the_learning_curve_and_refuses_to_start_the_run_again(experiment, tmp_path,
                                                                                      tsigl_cli):
    dst = tmp_path / "arch"
    code, out, _ = tsigl_cli("archive", str(experiment), "--out", str(dst), "--curves")
    res = json.loads(out)
    assert code == 0 and res["curves"] == ["soft1-s1"] and res["unfinished"] == [] and res["left_out"] == []
    run, src = dst / "runs" / "soft1-s1", experiment / "runs" / "soft1-s1"
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.jsonl", "progress.json"]
    assert (run / "metrics.jsonl").read_bytes() == (src / "metrics.jsonl").read_bytes()
    assert json.loads((run / "progress.json").read_text())["iterations_logged"] == 1
    assert json.loads((dst / "archive.json").read_text())["curves"]["soft1-s1"]["iterations_done"] == 1
    # neither the experiment nor train starts the run again over its shipped curve: one line, before any work
    for call in (lambda: run_experiment(_tiny(dst, methods=("soft1",)), log=lambda s: None),
                 lambda: train("skill2-reposition", "soft1", seed=1, out=run, resume=True, **SETTINGS)):
        with pytest.raises(ValueError, match="archived without checkpoints .*progress.json.*cannot resume"):
            call()
    assert (run / "metrics.jsonl").read_bytes() == (src / "metrics.jsonl").read_bytes()
    # a later curve replaces it; a curve never replaces a checkpoint that could resume
    assert archive_experiment(experiment, dst, replace=True, curves=True)["curves"] == ["soft1-s1"]
    with pytest.raises(ValueError, match="would drop or set back: soft1-s1"):
        archive_experiment(experiment, dst, replace=True)
    resumable = tmp_path / "resumable"
    archive_experiment(experiment, resumable, partial=True)
    with pytest.raises(ValueError, match="would drop or set back: soft1-s1"):
        archive_experiment(experiment, resumable, replace=True, curves=True)
    with pytest.raises(ValueError, match="not both"):
        archive_experiment(experiment, tmp_path / "x", partial=True, curves=True)
    # a run still training: the line being written when the copy is made is left out
    running = tmp_path / "running"
    shutil.copytree(experiment, running)
    with (running / "runs" / "soft1-s1" / "metrics.jsonl").open("a") as f:
        f.write('{"iteration": 1, "env_st')
    archive_experiment(running, tmp_path / "y", curves=True)
    assert (tmp_path / "y" / "runs" / "soft1-s1" / "metrics.jsonl").read_bytes() == (src / "metrics.jsonl").read_bytes()


def test_a_single_run_is_archived_with_its_policy_and_evaluations(tiny_run, experiment, tmp_path):
    src = tmp_path / "run"
    shutil.copytree(tiny_run, src)
    (src / "eval-train.json").write_text('{"objects": {}}')
    dst = tmp_path / "arch"
    res = archive_run(src, dst)
    assert res["checkpoint"] == "model_1.pt" and 0 < res["bytes"] < res["source_bytes"]
    assert sorted(p.name for p in dst.iterdir()) == ["archive.json", "config.json", "eval-train.json",
                                                     "metrics.jsonl", "model_1.pt"]
    rec = json.loads((dst / "archive.json").read_text())
    assert rec["run"] == "run" and rec["policy_sha256"] == policy_digest(src / "model_1.pt")
    env = _env()
    obs = env.get_observations()
    assert torch.equal(_actions(dst, env, obs), _actions(src, env, obs))
    with pytest.raises(FileExistsError, match="--replace"):
        archive_run(src, dst)
    assert archive_run(src, dst, replace=True)["checkpoint"] == "model_1.pt"
    with pytest.raises(ValueError, match="not an archive of a training run"):
        archive_run(src, experiment, replace=True)  # an experiment folder is never replaced by a run
    with pytest.raises(ValueError, match="has not finished"):
        archive_run(experiment / "runs" / "soft1-s1", tmp_path / "b")
    with pytest.raises(FileNotFoundError, match="no training run"):
        archive_run(tmp_path / "nothing", tmp_path / "c")
    # the command tells a run from an experiment, and refuses --partial for a run in one line
    cmd = [sys.executable, "-m", "tsigl.cli", "archive", str(src), "--out", str(tmp_path / "d"), "--partial"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == "error: --partial is for experiment folders; a single run is archived finished"
    r = subprocess.run(cmd[:-1], capture_output=True, text=True)
    assert r.returncode == 0 and json.loads(r.stdout)["checkpoint"] == "model_1.pt"
