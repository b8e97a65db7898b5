"""``tsigl experiment``: tiny-budget runs write raw data, figures, tables beside the paper's, and resume."""

import csv
import json
import subprocess
import sys

import pytest

import tsigl.tasks.base as base
from tsigl.experiments import paper, runner
from tsigl.experiments.grasp_test import GraspTestConfig
from tsigl.experiments.runner import ExperimentConfig, parse_runs, parse_seeds, plan, run_experiment
from tsigl.jsonio import read_jsonl
from tsigl.rl.train import PPOConfig, train
from tsigl.experiments.report import build_report

TINY_PPO = PPOConfig(hidden_dims=(16, 16), save_interval=1)
PNG = b"\x89PNG\r\n\x1a\n"


def _tiny(out, **kw) -> ExperimentConfig:
    base_kw = dict(seeds=(1,), steps=32, envs=8, out=str(out), methods=("tsigl",), threads=2, progress=False,
                   ppo=TINY_PPO, task_overrides=(("objects", ("cube",)),))
    return ExperimentConfig("ablation-skill2", **{**base_kw, **kw})


def test_tiny_ablation_resumes_an_interrupted_run_then_skips_it(tmp_path):
    out = tmp_path / "ablation-skill2"
    run_dir = out / "runs" / "tsigl-s1"
    # an interrupted run: 1 of the 2 planned iterations, checkpoint model_0.pt
    train("skill2-reposition", "tsigl", envs=8, steps=32, seed=1, out=run_dir, ppo=TINY_PPO, progress=False,
          max_iterations=1, threads=2, objects=("cube",))
    ck0 = (run_dir / "model_0.pt").stat().st_mtime_ns
    logs: list[str] = []
    res = run_experiment(_tiny(out), log=logs.append)
    assert res["trained"] == ["tsigl-s1"] and res["skipped"] == []
    assert any("expected wall time on this machine" in x for x in logs)
    assert any("resuming tsigl-s1" in x and "iteration 1/2" in x for x in logs)
    assert (run_dir / "model_0.pt").stat().st_mtime_ns == ck0  # continued, not retrained from scratch
    rows = read_jsonl(run_dir / "metrics.jsonl")
    assert [r["iteration"] for r in rows] == [0, 1]

    # raw data: the per-iteration CSV mirrors metrics.jsonl; curves aggregate it
    with (out / "data" / "runs" / "tsigl-s1.csv").open() as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == 2 and float(csv_rows[-1]["env_steps"]) == 2 * 16 * 8
    assert float(csv_rows[-1]["consecutive_successes_ema"]) == pytest.approx(rows[-1]["consecutive_successes_ema"])
    summary = json.loads((out / "summary.json").read_text())
    r = summary["results"]["tsigl"]
    assert r["final_ema_per_seed"] == [rows[-1]["consecutive_successes_ema"]]
    assert r["drops_per_seed"] == [rows[-1]["drops_total"]] and r["steps_per_env"] == 32
    assert r["paper_successes"] == 44.0 and r["paper_drops"] == 0.0
    assert (out / "learning_curves.png").read_bytes()[:8] == PNG
    table = (out / "table.md").read_text()
    row = next(ln for ln in table.splitlines() if ln.startswith("| TSIGL"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    emas = [r["consecutive_successes_ema"] for r in rows]
    assert cells[2] == "32" and cells[3] == f"{emas[-1]:.2f}"
    assert cells[4] == f"{sum(emas) / 2:.2f}"  # mean over the last 50 iterations: here both
    assert r["last50_ema_per_seed"] == [pytest.approx(sum(emas) / 2)]
    rates = [x["goal_success_rate"] for x in rows if x.get("goal_success_rate") is not None]
    assert cells[6] == (f"{sum(rates) / len(rates):.3f}" if rates else "—")  # per-goal rate, last 50 iterations
    assert cells[9] == paper.ABLATION_SKILL2["tsigl"][0].text and cells[10] == "0"
    # the learning curve as numbers: at each fifth of the 2 iterations, the window's mean EMA / drops so far
    curve = next(t for t in summary["tables"] if t["title"].endswith("learning curve"))
    assert curve["columns"] == ["method", "seed", "1/5: 16 steps", "2/5: 16 steps", "3/5: 32 steps",
                                "4/5: 32 steps", "5/5: 32 steps"]
    first, whole = f"{emas[0]:.1f} / {rows[0]['drops_total']}", f"{sum(emas) / 2:.1f} / {rows[1]['drops_total']}"
    assert curve["rows"] == [["TSIGL", "1", first, first, whole, whole, whole]]
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == "done" and "--steps 32 --envs 8" in meta["command"]
    assert meta["api_overrides"]["ppo"] == {"hidden_dims": [16, 16], "save_interval": 1}
    assert meta["versions"]["mujoco"] and meta["wall_s"] > 0
    assert meta["sessions"][-1]["versions"] == meta["versions"] and meta["versions"]["cpu"]  # per call, too

    # second call: everything is finished, nothing trains, nothing is rewritten in the run
    before = {p.name: p.stat().st_mtime_ns for p in run_dir.iterdir() if p.is_file()}
    res2 = run_experiment(_tiny(out), log=logs.append)
    assert res2["trained"] == [] and res2["skipped"] == ["tsigl-s1"]
    assert {p.name: p.stat().st_mtime_ns for p in run_dir.iterdir() if p.is_file()} == before
    assert len(json.loads((out / "meta.json").read_text())["sessions"]) == 2

    # a later call for another method: its table still shows the TSIGL run finished before, and says so;
    # a run folder of another budget is named in the notes, not mixed in
    train("skill2-reposition", "soft2", envs=8, steps=16, seed=1, out=out / "runs" / "soft2-s1", ppo=TINY_PPO,
          progress=False, threads=2, objects=("cube",))
    res3 = run_experiment(_tiny(out, methods=("soft1",)), log=logs.append)
    assert res3["trained"] == ["soft1-s1"]
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["results"]) == ["tsigl", "soft1"]
    assert summary["results"]["tsigl"]["final_ema_per_seed"] == [rows[-1]["consecutive_successes_ema"]]
    table = (out / "table.md").read_text()
    assert sum(ln.startswith("| TSIGL") or ln.startswith("| Soft 1") for ln in table.splitlines()) == 4  # table + curve
    assert "finished by earlier calls in this folder (meta.json lists their commands): tsigl-s1." in table
    assert "Not in this table: soft2-s1 (unfinished: 1/2 iterations)." in table
    # the table's command is the one that gives every run in it, not this call's --methods soft1
    assert summary["command"] == _tiny(out, methods=("tsigl", "soft1")).command()
    assert "--methods tsigl,soft1 " in summary["command"] and f"Command: `{summary['command']}`" in table
    assert (out / "data" / "runs" / "tsigl-s1.csv").exists() and (out / "data" / "runs" / "soft1-s1.csv").exists()
    # the report reads this folder: our number, the paper's and the command end up side by side
    meta = json.loads((out / "meta.json").read_text())
    rep = build_report(tmp_path, tmp_path / "report")
    assert rep["experiments"] == ["ablation-skill2"]
    md = (tmp_path / "report" / "README.md").read_text()
    assert summary["command"] in md and "~39 at 8k steps, 44 at ~40k steps" in md
    assert "--methods soft1 " in meta["command"]  # meta.json keeps this call's own command


def test_the_modules_that_write_the_tables_are_loaded_before_training(tmp_path, monkeypatch):
    # a run takes hours; if the package is updated meanwhile, a plot module first imported at the end would
    # be the new one on top of the old modules loaded at the start (this broke two finished runs' tables)
    monkeypatch.delitem(sys.modules, "tsigl.viz.plots", raising=False)
    loaded = []
    train_job = runner._train_job

    def recording(job, cfg, log):
        loaded.append("tsigl.viz.plots" in sys.modules)
        return train_job(job, cfg, log)

    monkeypatch.setattr(runner, "_train_job", recording)
    run_experiment(_tiny(tmp_path / "ablation-skill2"), log=lambda msg: None)
    assert loaded == [True]


def test_side_by_side_calls_keep_each_others_sessions(tmp_path, monkeypatch):
    # two calls train one folder, one per core (--methods tsigl and --methods soft1). Each read meta.json
    # when it started; the one that ends first must not drop the session the other added since
    out = tmp_path / "ablation-skill2"
    other_cmd = "tsigl experiment ablation-skill2 --methods soft1 --out " + str(out)
    train_job = runner._train_job

    def with_another_call_starting(job, cfg, log):
        meta = json.loads((out / "meta.json").read_text())
        meta["sessions"].append({"start": "2026-01-02T00:00:00+00:00", "command": other_cmd, "argv": None})
        (out / "meta.json").write_text(json.dumps({**meta, "status": "running", "command": other_cmd}))
        return train_job(job, cfg, log)

    monkeypatch.setattr(runner, "_train_job", with_another_call_starting)
    cfg = _tiny(out)
    run_experiment(cfg, log=lambda msg: None)
    meta = json.loads((out / "meta.json").read_text())
    assert [s["command"] for s in meta["sessions"]] == [cfg.command(), other_cmd]
    mine, other = meta["sessions"]
    assert mine["trained"] == ["tsigl-s1"] and mine["wall_s"] > 0 and "end" not in other
    # the folder's command and status are those of the call whose tables are on disk
    assert meta["status"] == "done" and meta["command"] == cfg.command()
    assert json.loads((out / "summary.json").read_text())["command"] == cfg.command()
    assert meta["wall_s"] == mine["wall_s"] and not list(out.glob(".*.tmp"))


def test_grasp_force_one_object_writes_the_paper_value_beside_ours(tmp_path):
    out = tmp_path / "grasp-force"
    cfg = ExperimentConfig("grasp-force", objects="cuboid", out=str(out), progress=False,
                           grasp=GraspTestConfig(ramp_rate=10.0, ramp_max_n=12.0))
    run_experiment(cfg, log=lambda s: None)
    raw = json.loads((out / "data" / "grasp" / "cuboid.json").read_text())["result"]
    assert raw["max_force_n"] >= 4.6  # the paper's pulse force is held
    row = next(ln for ln in (out / "table.md").read_text().splitlines() if ln.startswith("| cuboid"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{raw['max_force_n']:.2f}" and cells[3] == "held up to 8.6 N"
    assert cells[5] == f"{raw['return_error_mm']:.2f}"
    with (out / "data" / "grasp_force.csv").open() as f:
        assert [r["direction"] for r in csv.DictReader(f)] == ["+x", "-x", "+y", "-y", "+z", "-z"]
    assert (out / "slip_force.png").read_bytes()[:8] == PNG and (out / "pulse.png").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["paper"]["max_force"]["value"] == 8.6
    # cached: a second call with the same config does not rerun the test
    mtime = (out / "data" / "grasp" / "cuboid.json").stat().st_mtime_ns
    run_experiment(cfg, log=lambda s: None)
    assert (out / "data" / "grasp" / "cuboid.json").stat().st_mtime_ns == mtime


def test_estimate_uses_the_measured_speed_table(tmp_path):
    p = plan(ExperimentConfig("ablation-skill2", out=str(tmp_path / "a")))
    assert [j.key for j in p.runs] == [f"{m}-s{s}" for m in ("tsigl", "soft1", "soft2", "soft3") for s in (1, 2)]
    assert all(j.steps == 40000 and j.envs == 96 for j in p.runs)
    assert [j.ppo.gamma for j in p.runs][-1] == 0.995  # Soft 3: the higher γ
    est = runner.estimate(p)
    per_run = 2500 * 16 * 96 / runner.SPEED_TABLE["skill2-reposition"]["train"]
    assert runner.METHOD_SPEED_FACTOR["soft1"] == 1.2
    assert est["train_s"] == pytest.approx((2 + 6 / 1.2) * per_run)  # TSIGL x2, then the faster soft methods
    assert "expected wall time on this machine: ~28.2 h" in runner.describe(p, est)
    assert "SPEED_TABLE" in est["sources"]["tsigl-s2"] and "x 1.2 for soft3" in est["sources"]["soft3-s2"]
    p3 = plan(ExperimentConfig("e2e-skill3", out=str(tmp_path / "b"), seeds=(1,)))
    assert [j.steps for j in p3.runs] == [25000] * 3


def test_deploy_reuses_given_runs(tmp_path):
    run = tmp_path / "trained"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"task": "skill2-reposition", "method": "tsigl", "envs": 96,
                                                 "seed": 3, "steps_per_env": 64, "ppo": {}}))
    _fake_checkpoint(run / "model_3.pt")
    p = plan(ExperimentConfig("deploy", seeds=(1,), out=str(tmp_path / "d"), runs=parse_runs(f"skill2={run}")))
    assert [(j.key, j.reused) for j in p.runs] == [("skill2-tsigl-reused1", True), ("skill3-tsigl-s1", False)]
    grid = [f"search{a:+.3f}" for a in (-1, -0.75, -0.5, -0.25, 0, 0.25, 0.5, 0.75, 1)] + ["ftodg-best"]
    assert [(e.skill, runner._eval_label(e)) for e in p.evals] == [
        ("skill2", "ftodg"), ("skill2", "ftodg-kmax"), *(("skill2", g) for g in grid), ("skill2", "skill2-tsigl-reused1"),
        ("skill3", "ftodg"), ("skill3", "ftodg-kmax"), *(("skill3", g) for g in grid), ("skill3", "skill3-tsigl-s1")]
    with pytest.raises(ValueError, match="trained on 'skill2-reposition', but skill3 needs 'skill3-reorient'"):
        plan(ExperimentConfig("deploy", out=str(tmp_path / "d"), runs=parse_runs(f"skill3={run}")))
    with pytest.raises(FileNotFoundError, match="no trained run"):
        plan(ExperimentConfig("deploy", out=str(tmp_path / "d"), runs=parse_runs(f"skill2={tmp_path / 'nope'}")))


def test_deploy_compares_one_method_through_its_own_filter(tmp_path):
    run = _fake_run(tmp_path / "safe", "skill2-reposition", "tsigl-safe")
    cfg = ExperimentConfig("deploy", seeds=(2,), out=str(tmp_path / "d"), methods=("tsigl-safe",),
                           runs=parse_runs(f"skill2={run}"))
    p = plan(cfg)
    # skill 3 has no run given: it trains tsigl-safe; every fixed gain goes through tsigl-safe's filter
    assert [(j.key, j.method, j.reused) for j in p.runs] == [("skill2-tsigl-safe-reused1", "tsigl-safe", True),
                                                             ("skill3-tsigl-safe-s2", "tsigl-safe", False)]
    assert {e.method for e in p.evals} == {"tsigl-safe"}
    mid = runner._eval_settings(p.evals[0], cfg)
    assert mid["method"] == "tsigl-safe" and mid["policy"] == "ftodg" and "ftodg_action" not in mid
    # the paper's filter keeps the settings it had before methods were a choice (cached files stay valid)
    base = ExperimentConfig("deploy", seeds=(1,), out=str(tmp_path / "e"))
    assert "method" not in runner._eval_settings(plan(base).evals[0], base)
    assert "--methods tsigl-safe" in cfg.command()
    # a run of another method, two methods, a method deploy does not compare: one-line errors
    with pytest.raises(ValueError, match="trained with method 'tsigl-safe', but this deploy compares 'tsigl'"):
        plan(ExperimentConfig("deploy", out=str(tmp_path / "d"), runs=parse_runs(f"skill2={run}")))
    with pytest.raises(ValueError, match="give one --methods, got tsigl, tsigl-safe"):
        plan(ExperimentConfig("deploy", out=str(tmp_path / "d"), methods=("tsigl", "tsigl-safe")))
    with pytest.raises(ValueError, match="compares methods tsigl, tsigl-friction, tsigl-safe; got soft1"):
        ExperimentConfig("deploy", methods=("soft1",))


def test_deploy_evaluations_run_through_the_method(tmp_path, monkeypatch):
    import tsigl.rl.evaluate

    seen = []

    def fake_evaluate(run, **kw):
        seen.append((run, kw["policy"], kw["method"], kw.get("ftodg_action")))
        return {"objects": {}}

    monkeypatch.setattr(tsigl.rl.evaluate, "evaluate", fake_evaluate)
    for method in ("tsigl-safe", "tsigl"):
        cfg = ExperimentConfig("deploy", seeds=(1,), out=str(tmp_path / method), methods=(method,))
        p = plan(cfg)
        assert runner._run_eval(p.evals[1], cfg)  # K_max
    # the paper's filter is evaluate's default (None: the run's method, "tsigl" without a run)
    assert seen == [(None, "ftodg", "tsigl-safe", 1.0), (None, "ftodg", None, 1.0)]


def _fake_checkpoint(path):
    """A checkpoint with a stand-in actor: enough for the policy digest that keys cached evaluations."""
    import torch

    torch.save({"actor_state_dict": {"w": torch.zeros(2)}}, path)


def _fake_run(d, task, method="tsigl"):
    d.mkdir()
    (d / "config.json").write_text(json.dumps({"task": task, "method": method, "envs": 96, "seed": 1,
                                               "steps_per_env": 64, "ppo": {}}))
    _fake_checkpoint(d / "model_3.pt")
    return d


@pytest.mark.parametrize("method", ["tsigl", "tsigl-safe"])
def test_deploy_table_has_the_k_max_and_best_fixed_baselines(tmp_path, method):
    r2, r3 = (_fake_run(tmp_path / "r2", "skill2-reposition", method),
              _fake_run(tmp_path / "r3", "skill3-reorient", method))
    cfg = ExperimentConfig("deploy", out=str(tmp_path / "d"), runs=parse_runs(f"skill2={r2},skill3={r3}"),
                           methods=(method,))
    name = "TSIGL" if method == "tsigl" else method
    p = plan(cfg)
    search = [e for e in p.evals if e.skill == "skill2" and e.is_search]
    assert [e.ftodg_action for e in search] == [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0]
    # the search runs on the training objects, at its own size; the deploy evaluations on the evaluation objects
    s_search = runner._eval_settings(search[0], cfg)
    assert s_search["objects"] == ["cube", "cuboid", "cylinder", "cone"]
    assert (s_search["envs"], s_search["max_steps"]) == (16, 400)
    best_job = next(e for e in p.evals if e.skill == "skill2" and e.best_of)
    assert best_job.best_of == tuple(search) and runner._eval_label(best_job) == "ftodg-best"
    assert not runner._eval_cached(best_job, cfg)  # its search has not run: its action is unknown
    with pytest.raises(RuntimeError, match="best-fixed search of skill2 has not run yet"):
        runner._eval_settings(best_job, cfg)
    labels = [runner._eval_label(e) for e in p.evals if e.skill == "skill2"]
    assert labels.index("ftodg-best") > labels.index("search+1.000")  # in-process order: the search first

    def rate(a):  # a success rate that peaks at a = +0.5 on the training objects
        return 0.95 - 0.1 * (a - 0.5) ** 2

    value = {"ftodg": 10.0, "ftodg-kmax": 30.0, "ftodg-best": 25.0}
    for e in p.evals:
        if e.best_of:
            continue
        a = e.ftodg_action if e.is_search else 0.0
        v = value.get(runner._eval_label(e), 20.0)
        objs = {o: {"mean_consecutive_successes": v, "std": 1.0, "drops": int(v) // 10, "goal_success_rate": rate(a)}
                for o in (e.objects or paper.DEPLOY_OBJECTS)}
        runner._write_json(e.file, {"settings": {}, "result": {"objects": objs}, "wall_s": 1.0})
    for e in p.evals:
        if e.best_of:
            s = runner._eval_settings(e, cfg)
            assert s["ftodg_action"] == 0.5 and s["objects"] == list(paper.DEPLOY_OBJECTS)
            objs = {o: {"mean_consecutive_successes": 25.0, "std": 1.0, "drops": 4, "goal_success_rate": 0.9}
                    for o in paper.DEPLOY_OBJECTS}
            runner._write_json(e.file, {"settings": s, "result": {"objects": objs}, "wall_s": 1.0})
    summary = runner._summarize_deploy(p)
    table = summary["tables"][0]
    assert table["columns"][1:6] == ["FTODG (ours)", "FTODG (paper)", "FTODG at K_max (ours)",
                                     "best fixed, a = +0.50 (ours)", f"{name} (ours)"]
    row = table["rows"][0]
    assert row[0] == paper.DEPLOY_OBJECTS[0] and row[1] == "10.0" and row[3] == "30.0" and row[4] == "25.0"
    assert row[5].startswith("20.0") and row[7] == "+100 %" and row[9] == "-5.0" and row[-1] == "1 / 3 / 4 / 2"
    assert summary["results"]["skill2"][paper.DEPLOY_OBJECTS[0]]["ftodg_kmax"] == 30.0
    assert summary["results"]["best_fixed"]["skill2"]["action"] == 0.5
    st = summary["tables"][1]
    assert "best-fixed search" in st["title"] and len(st["rows"]) == 9
    best_row = next(r for r in st["rows"] if "(best)" in r[0])
    assert best_row[0] == "+0.50 (best)" and best_row[1] == "1500"  # K_max 2000 N/m at a = +0.5
    csv = (p.out / "data" / "deploy.csv").read_text()
    assert csv.count(",ftodg-kmax,") == 2 * len(paper.DEPLOY_OBJECTS)
    assert csv.count(",ftodg-best(+0.50),") == 2 * len(paper.DEPLOY_OBJECTS)
    assert csv.count(f"\n{'skill2'},{method},") == len(paper.DEPLOY_OBJECTS) and summary["results"]["method"] == method


def test_bad_input_raises_one_line_errors(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="unknown experiment 'foo'; valid experiments: grasp-force, ablation-skill2"):
        ExperimentConfig("foo")
    for bad in ("1,a", "", "1,1", "-2"):
        with pytest.raises(ValueError, match="bad seed list"):
            parse_seeds(bad)
    assert parse_seeds(" 1, 2,3") == (1, 2, 3)
    with pytest.raises(ValueError, match="steps must be a positive integer, got 0"):
        ExperimentConfig("deploy", steps=0)
    with pytest.raises(ValueError, match="envs must be a positive integer"):
        ExperimentConfig("deploy", envs=-1)
    with pytest.raises(ValueError, match="compares methods tsigl, e2e, e2e-nograv; got soft1"):
        ExperimentConfig("e2e-skill3", methods=("soft1",))
    with pytest.raises(ValueError, match="bad --runs item"):
        parse_runs("skill9=x")
    # a method missing from METHODS is caught at planning time, before anything is written
    # (a filtered copy, not delitem: restoring a deleted key would move it to the end of the dict and
    # change the order in which other tests' error messages list the methods)
    monkeypatch.setattr(base, "METHODS", {k: v for k, v in base.METHODS.items() if k != "soft2"})
    out = tmp_path / "abl"
    with pytest.raises(ValueError, match="missing from tsigl.tasks.base.METHODS: soft2"):
        run_experiment(ExperimentConfig("ablation-skill2", out=str(out)), log=lambda s: None)
    assert not out.exists()
    # a run folder holding a longer run than planned is refused
    d = tmp_path / "x" / "runs" / "tsigl-s1"
    d.mkdir(parents=True)
    (d / "model_9.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="trained for 10 iterations, more than the 2"):
        plan(_tiny(tmp_path / "x"))


def test_cli_errors_are_one_line():
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "experiment", "nope"], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == ("error: unknown experiment 'nope'; valid experiments: grasp-force, ablation-skill2, "
                                "e2e-skill3, e2e-skill3-easy, safety-skill2, safety-skill3, deploy, step-response")
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "experiment", "deploy", "--seeds", "1,x", "--dry-run"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: bad seed list '1,x'")
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "experiment", "deploy", "--set", "nope=1", "--dry-run"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: unknown task setting 'nope'; valid settings:")


def test_a_finished_run_under_other_task_settings_is_refused_not_reused(tmp_path):
    """A run folder made under another goal range must not pass as this experiment's finished run."""
    from tsigl.tasks.registry import task_config

    d = tmp_path / "old" / "runs" / "tsigl-s1"
    d.mkdir(parents=True)
    tcfg = task_config("skill2-reposition", method="tsigl", n_envs=8, seed=1, objects=("cube",), threads=2)
    stored = json.loads(json.dumps(tcfg.flat_dict(), default=list))  # flat, as runs recorded it then
    stored["goal_pos_range"] = [0.008, 0.008, 0.004]  # the pre-calibration default
    del stored["cbf_rate"]  # a field added later: absent means its default
    (d / "config.json").write_text(json.dumps({"task": "skill2-reposition", "method": "tsigl", "envs": 8,
                                               "seed": 1, "task_config": stored}))
    (d / "model_1.pt").write_bytes(b"")  # "finished": the planned 2 iterations
    with pytest.raises(ValueError, match=r"tsigl-s1 holds another run: its task settings differ: goal_pos_range "
                                         r"\[0.008, 0.008, 0.004\] -> \[0.0095, 0.0095, 0.0095\]; pass"):
        plan(_tiny(tmp_path / "old"))
    # with the run's own value passed, it is the same run again (cbf_rate's absence is no difference)
    old_range = (("objects", ("cube",)), ("goal_pos_range", (0.008, 0.008, 0.004)))
    p = plan(_tiny(tmp_path / "old", task_overrides=old_range))
    assert [j.key for j in p.runs] == ["tsigl-s1"]


def test_paper_sources_are_named_once_in_a_table_cell():
    succ, drop = paper.training_numbers("e2e-skill3", "tsigl")
    assert succ.source == "§4.2.3 TSIGL bullet; Fig. 7(b)" and drop.source == "§4.2.3 TSIGL bullet; Fig. 7(b) table"
    assert runner._join_sources(succ, drop) == "§4.2.3 TSIGL bullet; Fig. 7(b); Fig. 7(b) table"
    assert runner._join_sources(None, drop) == drop.source
    assert runner._join_sources(None, None) == "—"


def test_estimate_takes_the_speed_of_earlier_seeds_of_the_same_method(tmp_path):
    out = tmp_path / "a"
    p = plan(ExperimentConfig("ablation-skill2", out=str(out), seeds=(1, 2), methods=("tsigl", "soft1")))

    def fake_run(key, method, envs, speeds):
        d = out / "runs" / key
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({"task": "skill2-reposition", "method": method, "envs": envs}))
        (d / "metrics.jsonl").write_text("".join(json.dumps({"steps_per_s": v}) + "\n" for v in speeds))

    fake_run("tsigl-s1", "tsigl", 96, [300.0, 400.0, 380.0])  # an unfinished earlier seed: median 380
    fake_run("tsigl-s7", "tsigl", 16, [50.0])  # other envs: not a sibling
    fake_run("soft1-s9", "soft1", 96, [])  # nothing logged yet
    est = runner.estimate(p)
    assert est["sources"]["tsigl-s1"] == "380 env-steps/s (median of this run's logged iterations)"
    assert est["sources"]["tsigl-s2"] == "380 env-steps/s (median logged by tsigl-s1 in this folder)"
    assert "SPEED_TABLE" in est["sources"]["soft1-s2"]
    fake_run("soft1-s3", "soft1", 96, [500.0])
    fake_run("tsigl-s3", "tsigl", 96, [420.0])
    est = runner.estimate(p)
    assert est["sources"]["tsigl-s2"] == "400 env-steps/s (median logged by tsigl-s1, tsigl-s3 in this folder)"
    assert est["sources"]["soft1-s1"] == "500 env-steps/s (median logged by soft1-s3 in this folder)"
    # no fake run holds a checkpoint, so every run has all its 2500 iterations left
    assert est["train_s"] == pytest.approx(16 * 96 * 2500 * (1 / 380 + 1 / 400 + 2 / 500))


def test_cpu_model_names_the_cpu_and_its_vector_extensions():
    from tsigl.experiments.runner import cpu_model

    x86 = ("processor\t: 0\nmodel name\t: AMD EPYC 9654\nflags\t\t: fpu sse2 avx avx2 fma avx512f avx512bw\n\n"
           "processor\t: 1\nmodel name\t: AMD EPYC 9654\nflags\t\t: fpu sse2\n")
    assert cpu_model(x86) == "AMD EPYC 9654 (avx512f avx2 fma)"  # the first core's entry
    arm = "processor\t: 0\nFeatures\t: fp asimd evtstrm crc32\nCPU part\t: 0xd0c\n"
    assert cpu_model(arm) == "0xd0c (asimd)"
    assert cpu_model("model name\t: Old CPU\nflags\t: fpu sse2\n") == "Old CPU (no listed SIMD)"


def test_the_estimate_counts_the_best_fixed_levels_at_their_own_size(tmp_path):
    from tsigl.experiments.estimate import SPEED_TABLE

    r2, r3 = _fake_run(tmp_path / "r2", "skill2-reposition"), _fake_run(tmp_path / "r3", "skill3-reorient")
    kw = dict(out=str(tmp_path / "d"), runs=parse_runs(f"skill2={r2},skill3={r3}"), eval_max_steps=100, eval_envs=8)
    full = runner.estimate(plan(ExperimentConfig("deploy", **kw)))["eval_s"]
    small = runner.estimate(plan(ExperimentConfig("deploy", search_envs=4, search_max_steps=50, **kw)))["eval_s"]
    # per skill 9 levels x 4 training objects: (16 x 400 - 4 x 50) env-steps each less at the smaller size
    less = sum(9 * 4 * (16 * 400 - 4 * 50) / SPEED_TABLE[t]["eval"] for t in ("skill2-reposition", "skill3-reorient"))
    assert full - small == pytest.approx(less)
    text = runner.describe(plan(ExperimentConfig("deploy", **kw)), runner.estimate(plan(ExperimentConfig("deploy", **kw))))
    assert "8 evaluations x 4 objects, 8 envs each" in text  # per skill: mid, K_max, best fixed, the run
    assert "best-fixed search: 18 levels x 4 training objects, 16 envs x 400 steps each" in text
