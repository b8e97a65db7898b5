"""``tsigl experiment --cluster ray``: a tiny grid on a 2-CPU local Ray matches the same grid run in-process,
number for number, with and without a shared filesystem; a worker killed mid-run resumes its run."""

import json
import signal
import subprocess
import sys
import textwrap

import pytest

from tsigl.experiments import cluster
from tsigl.experiments.runner import ExperimentConfig
from tsigl.rl.train import PPOConfig

TINY_PPO_KW = dict(hidden_dims=(16, 16), save_interval=1)
TINY_PPO = PPOConfig(**TINY_PPO_KW)
TIMING = ("collect_time", "learn_time", "steps_per_s", "resumed", "resumed_episodes")
"""Metrics that differ between a run and its resumed twin: wall times, and the marks of a resume."""


TINY = dict(seeds=(1,), steps=64, envs=8, threads=1, progress=False, task_overrides=(("objects", ("cube",)),))
"""4 iterations of 8 envs on the cube (with :data:`TINY_PPO`)."""
TINY_DEPLOY = dict(eval_envs=2, eval_max_steps=2, search_levels=2, search_envs=2, search_max_steps=2)
"""deploy: 2 runs (skills 2 and 3) and 12 evaluations of 2 envs x 2 steps: per skill mid gains, K_max, two
best-fixed levels and the best of them, and the trained run."""


def _tiny(name, out) -> ExperimentConfig:
    extra = TINY_DEPLOY if name == "deploy" else {"methods": ("tsigl",)}
    return ExperimentConfig(name, out=str(out), ppo=TINY_PPO, **TINY, **extra)


def _metrics(run_dir):
    return [{k: v for k, v in json.loads(ln).items() if k not in TIMING}
            for ln in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _result(path):
    res = json.loads(path.read_text())["result"]
    if "checkpoint" in res:  # the run folder differs between the two experiment folders
        res["checkpoint"] = res["checkpoint"].rsplit("/", 1)[-1]
    return res


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The deploy grid run in-process, in a fresh interpreter that must not import ray."""
    out = tmp_path_factory.mktemp("local") / "deploy"
    code = textwrap.dedent(f"""
        import sys
        from tsigl.experiments.runner import ExperimentConfig, run_experiment
        from tsigl.rl.train import PPOConfig
        cfg = ExperimentConfig("deploy", out={str(out)!r}, ppo=PPOConfig(**{TINY_PPO_KW!r}), **{TINY!r}, **{TINY_DEPLOY!r})
        res = run_experiment(cfg, log=lambda s: None)
        assert res["trained"] == ["skill2-tsigl-s1", "skill3-tsigl-s1"], res["trained"]
        print("ray imported:", "ray" in sys.modules)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    (out / "stdout.txt").write_text(r.stdout)
    return out


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    # ray.init installs its own SIGTERM/SIGINT handlers and shutdown leaves them: put back the ones found,
    # so later tests in this process see the signal handling they would see alone
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    ray.init(address="local", num_cpus=2, log_to_driver=False, include_dashboard=False)
    yield
    ray.shutdown()
    for s, h in handlers.items():
        signal.signal(s, h)


@pytest.mark.slow
def test_deploy_grid_on_ray_matches_the_local_run(local, ray_cluster, tmp_path):
    out = tmp_path / "deploy"
    logs: list[str] = []
    res = cluster.run_experiment_on_ray(_tiny("deploy", out), log=logs.append)
    assert res["trained"] == ["skill2-tsigl-s1", "skill3-tsigl-s1"] and res["skipped"] == []
    assert any("runs write to the shared experiment folder" in x for x in logs)
    for key in res["trained"]:
        assert _metrics(out / "runs" / key) == _metrics(local / "runs" / key)
        summary = json.loads((out / "runs" / key / "run_summary.json").read_text())
        assert summary["finished"] and summary["node"]
    evals = sorted(p.name for p in (local / "data" / "eval").iterdir())
    assert len(evals) == 12 and sorted(p.name for p in (out / "data" / "eval").iterdir()) == evals
    for name in evals:
        assert _result(out / "data" / "eval" / name) == _result(local / "data" / "eval" / name)
    # the same folder, tables and meta.json as a local call (which names its own --out)
    mine, theirs = (json.loads((d / "summary.json").read_text()) for d in (out, local))
    assert {k: v for k, v in mine.items() if k != "command"} == {k: v for k, v in theirs.items() if k != "command"}
    assert (out / "table.md").exists() and json.loads((out / "meta.json").read_text())["status"] == "done"
    # progress: one line per run, with its steps, success EMA, drops and node
    block = next(x for x in logs if x.startswith("deploy: every task has ended"))
    line = next(ln for ln in block.splitlines() if "skill2-tsigl-s1 " in ln and "finished" in ln)
    assert "iteration 4/4, 64/64 steps/env, success EMA" in line and "drops, on " in line
    assert not list(out.glob(cluster.MARKER_PREFIX + "*"))

    # a second call finds every run finished and every evaluation cached: nothing is submitted
    res2 = cluster.run_experiment_on_ray(_tiny("deploy", out), log=logs.append)
    assert res2["trained"] == [] and res2["skipped"] == ["skill2-tsigl-s1", "skill3-tsigl-s1"]


@pytest.mark.slow
@pytest.mark.parametrize("shared_fs", [True, False], ids=["shared-fs", "no-shared-fs"])
def test_a_killed_worker_resumes_its_run_from_the_last_checkpoint(local, ray_cluster, tmp_path, shared_fs):
    # the task kills its own process once model_2.pt exists (first attempt only); Ray starts it again and the
    # run goes on from its newest checkpoint: on the shared folder, or the one shipped back to the driver
    out, marker = tmp_path / "ablation-skill2", tmp_path / "killed"
    res = cluster.run_experiment_on_ray(_tiny("ablation-skill2", out), log=lambda s: None, shared_fs=shared_fs,
                                        kill_after_checkpoint=("tsigl-s1", str(marker), 2))
    assert marker.exists() and res["trained"] == ["tsigl-s1"]
    run = out / "runs" / "tsigl-s1"
    rows = [json.loads(ln) for ln in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3]
    resumed = [r["iteration"] for r in rows if r.get("resumed")]
    assert resumed and min(resumed) >= 1 and all(r.get("resumed_episodes", "restored") == "restored" for r in rows)
    if not shared_fs:  # one task per checkpoint: each came back, whole
        assert sorted(p.name for p in run.glob("model_*.pt")) == [f"model_{i}.pt" for i in range(4)]
    # the same numbers as the uninterrupted local run of this task, method, seed and budget
    assert _metrics(run) == _metrics(local / "runs" / "skill2-tsigl-s1")


def test_cluster_ray_without_ray_installed_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    from tsigl import cli

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ValueError, match=r"^--cluster ray needs Ray, which is not installed: "
                                         r"pip install 'tsigl\[cluster\]'$"):
        cluster.run_experiment_on_ray(_tiny("ablation-skill2", tmp_path / "x"))
    assert not (tmp_path / "x").exists()  # refused before anything is written
    monkeypatch.setattr(sys, "argv", ["tsigl", "experiment", "ablation-skill2", "--cluster", "ray",
                                      "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit) as e:
        cli.main()
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err == "error: --cluster ray needs Ray, which is not installed: pip install 'tsigl[cluster]'\n"
    monkeypatch.setattr(sys, "argv", ["tsigl", "experiment", "ablation-skill2", "--cluster", "dask"])
    with pytest.raises(SystemExit):
        cli.main()
    assert capsys.readouterr().err == "error: unknown --cluster 'dask'; valid: ray\n"


def test_a_local_experiment_does_not_import_ray(local):
    # the `local` fixture ran a whole experiment in a fresh interpreter, without --cluster
    assert (local / "stdout.txt").read_text().splitlines()[-1] == "ray imported: False"
