"""``tsigl claims``: every verdict follows the results folder, a missing run gives a "missing" row, and the
README's claims table is the generated one."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tsigl.cli import app
from tsigl.experiments import paper
from tsigl.experiments.claims import Results, claims, marked_block, render_markdown, replace_block

REPO = Path(__file__).resolve().parents[2]
KEYS = ["skill1-grasp", "skill2-tsigl-successes", "skill2-tsigl-drops", "skill2-soft-drops", "skill2-soft-successes",
        "skill2-soft-diverge", "skill3-tsigl-successes", "skill3-tsigl-drops", "skill3-e2e", "skill3-nograv",
        "skill3-easy", "deploy-skill2", "deploy-skill3", "step-response",
        "skill2-learnt-vs-best-fixed", "skill3-learnt-vs-best-fixed", "skill2-learnt-vs-best-fixed-tsigl-safe",
        "skill3-learnt-vs-best-fixed-tsigl-safe", "skill2-friction-rows",
        "safe-stress", "safe-training"]


def _method(last50, drops, steps):
    return {"last50_ema_per_seed": last50, "drops_per_seed": drops, "drops_mean": sum(drops) / len(drops),
            "seeds": list(range(1, len(last50) + 1)), "steps_per_env": steps, "final_ema_per_seed": last50}


def _experiment(root, name, experiment, steps, methods, curves=None):
    d = root / name
    (d / "data" / "runs").mkdir(parents=True)
    summary = {"experiment": experiment, "command": f"tsigl experiment {experiment} --seeds 1 --steps {steps} "
                                                    f"--envs 96 --out results/{name} --methods tsigl",
               "results": {m: _method(*v, steps) for m, v in methods.items()}}
    (d / "summary.json").write_text(json.dumps(summary))
    for key, ema in (curves or {}).items():
        with (d / "data" / "runs" / f"{key}.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["iteration", "consecutive_successes_ema"])
            w.writerows(enumerate(ema))


def _eval(root, name, task, policy, means, **extra):
    (root / "evals").mkdir(exist_ok=True)
    objs = {o: {"mean_consecutive_successes": m, "std": 1.0, "drops": 0} for o, m in zip(paper.DEPLOY_OBJECTS, means)}
    (root / "evals" / f"{name}.json").write_text(json.dumps({"task": task, "policy": policy, "method": "tsigl",
                                                             "envs": 96, "objects": objs, **extra}))


@pytest.fixture
def results(tmp_path):
    """A tiny results folder: skill 2 where TSIGL wins everything, skill 3 where it loses to K_max."""
    flat, diverging = [30.0] * 120, [30.0] * 60 + [5.0] * 60
    _experiment(tmp_path, "ablation", "ablation-skill2", 40000, {
        "tsigl": ([43.0, 41.0], [0, 0]), "soft1": ([20.0, 21.0], [300, 500]), "soft2": ([22.0, 20.0], [100, 90]),
        "soft3": ([41.0, 42.0], [0, 0])},
        curves={"soft1-s1": diverging, "soft1-s2": diverging, "soft2-s1": diverging, "soft2-s2": flat})
    _experiment(tmp_path, "e2e", "e2e-skill3", 25008, {
        "tsigl": ([30.0, 32.0], [0, 3]), "e2e": ([1.0, 1.2], [3000, 3500]), "e2e-nograv": ([2.5, 2.7], [1000, 1200])})
    task = "skill3-reorient"
    _eval(tmp_path, "s1", task, "trained", [40, 30, 20, 10], checkpoint="results/e2e/runs/tsigl-s1/model_9.pt")
    _eval(tmp_path, "s2", task, "trained", [41, 31, 21, 11], checkpoint="results/e2e/runs/tsigl-s2/model_9.pt")
    _eval(tmp_path, "mid", task, "ftodg", [30, 31, 10, 5], ftodg_action=0.0)
    _eval(tmp_path, "kmax", task, "ftodg", [50, 50, 50, 50], ftodg_action=1.0)
    # the best fixed gain of the training objects, a = +0.5, and its evaluation: TSIGL (std 1, 96 envs: two
    # standard errors of a difference are 0.29) is above it by 10.0 / 9.0, 0.2 (not enough) / 1.2, and below
    (tmp_path / "evals" / "best-fixed-skill3.json").write_text(json.dumps(
        {"task": task, "method": "tsigl", "objects": ["cube"], "best_action": 0.5, "k_max": 10.0}))
    _eval(tmp_path, "best", task, "ftodg", [30, 29.8, 25, 5], ftodg_action=0.5)
    # a search beyond the paper's range explores it; it is not the bar (sorted last, so a plain "last search" pick
    # would take it; its best level is not evaluated here)
    (tmp_path / "evals" / "zz-wide-search.json").write_text(json.dumps(
        {"task": task, "method": "tsigl", "objects": ["cube"], "best_action": 0.0, "k_max": 40.0,
         "task_overrides": {"k_max": 40.0}}))
    # stress, both skills: tsigl-safe holds 0 drops in 3 x 340,000 env-steps but K_max loses 6 % of the paper
    # filter's goal rate on the spam can (0.92 / 0.98); a run with the grasp screen set by hand is not the method's
    rates = {"tuna_can": (0.99, 1.0), "spam_can": (0.92, 0.98), "triangular_prism": (0.96, 0.99),
             "mustard_bottle": (0.97, 0.92), "cube": (0.5, 0.99)}
    for method, policy, drops, overrides in [("tsigl-safe", "random", 0, {}), ("tsigl-safe", "bang-bang", 0, {}),
                                             ("tsigl-safe", "kmax", 0, {}), ("tsigl", "kmax", 20, {}),
                                             ("tsigl", "kmax", 0, {"grasp_screen": True})]:
        for stask in ("skill2-reposition", "skill3-reorient"):
            d = tmp_path / "stress-1e6" / f"{stask}-{method}-{policy}-{len(overrides)}"
            d.mkdir(parents=True)
            col = 0 if method == "tsigl-safe" else 1
            (d / "result.json").write_text(json.dumps({
                "task": stask, "method": method, "policy": policy, "task_overrides": overrides,
                "total": {"env_steps": 340_000, "drops": drops},
                "objects": {o: {"goal_success_rate": r[col] if not overrides else 0.92} for o, r in rates.items()}}))
    # tsigl-safe at the paper's budget: skill 2, two seeds without a drop in training; deployed, seed 1 drops
    # nothing and seed 2 once; no skill-3 runs. Mid gains through tsigl-safe are not the paper's baseline.
    _experiment(tmp_path, "safety", "safety-skill2", 40000, {"tsigl-safe": ([30.0, 31.0], [0, 0])})
    for seed, drops in ((1, 0), (2, 1)):
        _eval(tmp_path, f"safe-s{seed}", "skill2-reposition", "trained", [30, 30, 30, 30], method="tsigl-safe",
              checkpoint=f"results/safety/runs/tsigl-safe-s{seed}/model_9.pt")
        e = json.loads((tmp_path / "evals" / f"safe-s{seed}.json").read_text())
        e["objects"]["mustard_bottle"]["drops"] = drops
        (tmp_path / "evals" / f"safe-s{seed}.json").write_text(json.dumps(e))
    _eval(tmp_path, "safe-mid", task, "ftodg", [1, 1, 1, 1], ftodg_action=0.0, method="tsigl-safe")
    # skill 2's best fixed gain through tsigl-safe is K_max: the learnt seeds (30 everywhere) beat it on the tuna
    # can and the prism, tie the spam can within two standard errors and lose on the bottle
    (tmp_path / "evals" / "best-fixed-skill2-safe.json").write_text(json.dumps(
        {"task": "skill2-reposition", "method": "tsigl-safe", "objects": ["cube"], "best_action": 1.0,
         "k_max": 2000.0}))
    _eval(tmp_path, "safe-kmax", "skill2-reposition", "ftodg", [29, 29.8, 20, 40], ftodg_action=1.0,
          method="tsigl-safe")
    # the same action over a wider gain range is another task: read last, it would replace the row above
    _eval(tmp_path, "zz-safe-kmax-wide", "skill2-reposition", "ftodg", [0, 0, 0, 0], ftodg_action=1.0,
          method="tsigl-safe", task_overrides={"k_max": 8000.0})
    return tmp_path


def test_every_verdict_is_computed_from_the_folder(results):
    rows = {r.key: r for r in claims(results)}
    assert list(rows) == KEYS
    v = {k: r.reproduced for k, r in rows.items()}
    assert v["skill2-tsigl-successes"] is True  # 42 >= 0.9 x 44
    assert v["skill2-tsigl-drops"] is True
    assert v["skill2-soft-drops"] == "partial"  # soft1 and soft2 drop more than TSIGL, soft3 as few
    assert rows["skill2-soft-drops"].ours.startswith("TSIGL 0; Soft 1 400, Soft 2 95, Soft 3 0 ")
    assert v["skill2-soft-successes"] == "partial"  # soft1 and soft2 lower, soft3 level
    assert v["skill2-soft-diverge"] == "partial"  # three of four runs fall to 1/6 of their peak
    assert v["skill3-tsigl-successes"] is False  # 31 < 0.9 x 42
    assert v["skill3-tsigl-drops"] is False  # seed 2 dropped 3
    assert v["skill3-e2e"] is True  # 1.1 / 31 < 10 %, 3250 drops
    assert v["skill3-nograv"] is True  # 1100 <= half of 3250, and 2.6 vs 1.1 apart
    assert v["deploy-skill3"] == "partial"  # above mid gains on three objects, below on the spam can
    assert rows["deploy-skill3"].ours.startswith("FTODG / TSIGL: tuna 30.0 / 40.0, 41.0; spam 31.0 / 30.0, 31.0")
    assert v["skill3-learnt-vs-best-fixed"] == "partial"
    assert rows["skill3-learnt-vs-best-fixed"].ours == ("best fixed a = +0.50 (gain 7.5) / TSIGL: tuna 30.0 / 40.0, "
                                                       "41.0; spam 29.8 / 30.0, 31.0; prism 25.0 / 20.0, 21.0; "
                                                       "bottle 5.0 / 10.0, 11.0")
    assert rows["skill3-learnt-vs-best-fixed"].sources[:2] == ("evals/best-fixed-skill3.json", "evals/best.json")
    # the same comparison through tsigl-safe reads only tsigl-safe's search, fixed gains and runs
    safe = rows["skill2-learnt-vs-best-fixed-tsigl-safe"]
    assert safe.reproduced == "partial"
    assert safe.ours == ("best fixed a = +1.00 (gain 2000) / tsigl-safe: tuna 29.0 / 30.0, 30.0; spam 29.8 / 30.0, "
                         "30.0; prism 20.0 / 30.0, 30.0; bottle 40.0 / 30.0, 30.0")
    assert safe.sources[:2] == ("evals/best-fixed-skill2-safe.json", "evals/safe-kmax.json")
    assert ("tsigl eval --policy ftodg --task skill2-reposition --method tsigl-safe --ftodg-action 1 --objects "
            "tuna_can,spam_can,triangular_prism,mustard_bottle --envs 96 --json") in safe.commands
    assert v["skill2-learnt-vs-best-fixed"] == "missing"  # no search through the paper's filter in skill 2
    assert v["skill3-learnt-vs-best-fixed-tsigl-safe"] == "missing"
    # the command that gives every run: all seeds, no --methods; evaluations name their run
    assert rows["skill2-tsigl-drops"].commands == (
        "tsigl experiment ablation-skill2 --seeds 1,2 --steps 40000 --envs 96 --out results/ablation",)
    assert "tsigl eval --run results/e2e/runs/tsigl-s1 --objects tuna_can,spam_can,triangular_prism,mustard_bottle" \
           " --envs 96 --json" in rows["deploy-skill3"].commands
    assert "evals/mid.json" in rows["deploy-skill3"].sources
    # both skills 0 drops in 1,020,000 env-steps; K_max's rate shares 0.99, 0.939, 0.970, 1.054 (the cube is no
    # evaluation object, and the screened tsigl run is not the paper's filter on its grasps)
    assert v["safe-stress"] == "partial"
    # the fixture's results name no revision: revision 1, named since tsigl-safe has had a second
    assert rows["safe-stress"].ours == ("drops; K_max rate over tsigl's: " + "; ".join(
        f"skill {k} (tsigl-safe revision 1): 0 in 1,020,000, tuna 0.990, spam 0.939, prism 0.970, bottle 1.054"
        for k in (2, 3)))
    assert len(rows["safe-stress"].sources) == 8
    # the tsigl-safe deployments are not tsigl's (checkpoint folder tsigl-safe-sN, the filter's name in "method")
    assert rows["deploy-skill3"].ours.startswith("FTODG / TSIGL: tuna 30.0 / 40.0, 41.0")
    assert rows["safe-training"].reproduced is False  # skill 2: seed 2 drops once deployed; skill 3: no runs
    assert rows["safe-training"].ours == ("drops: skill 2: training 0, 0 (seeds 1, 2) (tsigl: 0, 0), "
                                          "deployment 0, 1 (seeds 1, 2); skill 3: no runs")
    e = json.loads((results / "evals" / "safe-s2.json").read_text())
    e["objects"]["mustard_bottle"]["drops"] = 0
    (results / "evals" / "safe-s2.json").write_text(json.dumps(e))
    assert {r.key: r for r in claims(results)}["safe-training"].reproduced == "partial"  # skill 2 holds
    # one seed, no drop yet: still partial, not no
    s = json.loads((results / "safety" / "summary.json").read_text())
    s["results"]["tsigl-safe"] |= {"seeds": [1], "drops_per_seed": [0]}
    (results / "safety" / "summary.json").write_text(json.dumps(s))
    row = {r.key: r for r in claims(results)}["safe-training"]
    assert row.reproduced == "partial" and row.ours.startswith("drops: skill 2: training 0 (seed 1) (tsigl: 0, 0)")


def test_missing_runs_give_missing_rows_never_fewer_rows(results, tmp_path_factory):
    rows = {r.key: r for r in claims(results)}
    for k in ("skill1-grasp", "skill3-easy", "deploy-skill2", "step-response", "skill2-friction-rows",
              "skill2-learnt-vs-best-fixed"):
        assert rows[k].reproduced == "missing" and rows[k].ours.startswith("missing"), k
        assert rows[k].commands, k  # the command that would make them
    # a method missing from a finished experiment
    s = json.loads((results / "ablation" / "summary.json").read_text())
    del s["results"]["soft3"]
    (results / "ablation" / "summary.json").write_text(json.dumps(s))
    rows = {r.key: r for r in claims(results)}
    assert rows["skill2-soft-drops"].reproduced == "missing" and "soft3" in rows["skill2-soft-drops"].ours
    assert rows["skill2-tsigl-drops"].reproduced is True
    # runs shorter than the paper's budget do not count
    s["results"]["tsigl"]["steps_per_env"] = 600
    (results / "ablation" / "summary.json").write_text(json.dumps(s))
    assert {r.key: r for r in claims(results)}["skill2-tsigl-drops"].reproduced == "missing"
    # one drop in the stress runs: no
    f = next((results / "stress-1e6").glob("skill3-reorient-tsigl-safe-random-*/result.json"))
    res = json.loads(f.read_text())
    res["total"]["drops"] = 1
    f.write_text(json.dumps(res))
    assert {r.key: r for r in claims(results)}["safe-stress"].reproduced is False
    # an empty folder: every row, each missing
    empty = claims(tmp_path_factory.mktemp("empty"))
    assert [r.key for r in empty] == KEYS and {r.reproduced for r in empty} == {"missing"}


def test_the_readme_claims_table_is_the_generated_one():
    generated = render_markdown(claims(REPO / "reference-results"), "summary")
    readme = (REPO / "README.md").read_text()
    assert marked_block(readme, "claims-summary") == generated, \
        "README.md's claims table is stale: run `tsigl claims --write README.md`"
    doc = (REPO / "docs" / "results" / "claims.md").read_text()
    assert marked_block(doc, "claims-commands") == render_markdown(claims(REPO / "reference-results"), "commands"), \
        "docs/results/claims.md is stale: run `tsigl claims --write docs/results/claims.md`"


def test_write_rewrites_between_the_markers_only(results, tmp_path):
    text = "a\n<!-- claims:begin -->\nold\n<!-- claims:end -->\nb\n"
    assert replace_block(text, "new\n") == "a\n<!-- claims:begin -->\nnew\n<!-- claims:end -->\nb\n"
    with pytest.raises(ValueError, match="markers"):
        replace_block("no markers", "x")
    doc = tmp_path / "doc.md"
    doc.write_text(text + "<!-- claims-commands:begin -->\n<!-- claims-commands:end -->\n"
                   "<!-- claims-summary:begin -->\n<!-- claims-summary:end -->\n")
    out = CliRunner().invoke(app, ["claims", "--results", str(results), "--write", str(doc)])
    assert out.exit_code == 0, out.output
    rows = claims(results)
    assert marked_block(doc.read_text()) == render_markdown(rows)
    assert marked_block(doc.read_text(), "claims-commands") == render_markdown(rows, "commands")
    assert marked_block(doc.read_text(), "claims-summary") == render_markdown(rows, "summary")
    summary = render_markdown(rows, "summary").splitlines()
    assert summary[0] == "| claim | paper's figure | reproduced |" and len(summary) == len(rows) + 2
    with pytest.raises(ValueError, match="unknown table style 'wide'"):
        render_markdown(rows, "wide")
    assert doc.read_text().startswith("a\n") and "\nb\n" in doc.read_text()


def test_cli_json_markdown_and_one_line_errors(results):
    runner = CliRunner()
    out = runner.invoke(app, ["claims", "--results", str(results), "--json"])
    assert out.exit_code == 0, out.output
    assert [r["key"] for r in json.loads(out.output)] == KEYS
    out = runner.invoke(app, ["claims", "--results", str(results), "--markdown"])
    assert out.output == render_markdown(claims(results))
    out = runner.invoke(app, ["claims", "--results", str(results), "--markdown", "--style", "summary"])
    assert out.output == render_markdown(claims(results), "summary")
    bad = subprocess.run([sys.executable, "-m", "tsigl.cli", "claims", "--results", str(results / "nope")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "no results folder" in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "tsigl.cli", "claims", "--results", str(results), "--markdown",
                          "--style", "wide"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "unknown --style 'wide'" in bad.stderr


def test_eval_commands_name_the_shipped_copy_of_a_run(tmp_path):
    # results/safety-skill2 shipped as safety-skill2-paper: the command names the copy, found by its experiment
    _experiment(tmp_path, "safety-skill2-paper", "safety-skill2", 40000, {"tsigl-safe": ([30.0], [0])})
    (tmp_path / "safety-skill2-paper" / "runs" / "tsigl-safe-s1").mkdir(parents=True)
    r = Results.load(tmp_path)
    e = {"task": "skill2-reposition", "policy": "trained", "envs": 96, "objects": {"tuna_can": {}},
         "checkpoint": "results/safety-skill2/runs/tsigl-safe-s1/model_9.pt"}
    assert r.eval_command(e) == (f"tsigl eval --run {tmp_path.name}/safety-skill2-paper/runs/tsigl-safe-s1 "
                                 "--objects tuna_can --envs 96 --json")
    # a run not shipped keeps the path it was evaluated at; fixed gains name their filter unless it is the paper's
    assert r.eval_command(e | {"checkpoint": "results/other/runs/tsigl-s1/model_9.pt"}).startswith(
        "tsigl eval --run results/other/runs/tsigl-s1 ")
    ftodg = {"task": "skill3-reorient", "policy": "ftodg", "ftodg_action": 1.0, "envs": 96, "objects": {"spam_can": {}}}
    assert r.eval_command(ftodg | {"method": "tsigl-safe"}) == (
        "tsigl eval --policy ftodg --task skill3-reorient --method tsigl-safe --ftodg-action 1 --objects spam_can "
        "--envs 96 --json")
    assert "--method" not in r.eval_command(ftodg | {"method": "tsigl"})


def test_each_row_says_which_grasp_version_its_sources_ran(tmp_path):
    import json

    from tsigl.experiments.provenance import grasp_versions, task_label

    old = tmp_path / "exp" / "runs" / "tsigl-s1"
    new = tmp_path / "exp2" / "runs" / "tsigl-s1"
    for run, task in ((old, {"f_d": 400.0}), (new, {"f_d": 400.0, "grasp_version": 2})):
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"task": "skill2-reposition", "task_config": task}))
        (run / "metrics.jsonl").write_text("{}\n")
    (tmp_path / "evals").mkdir()
    (tmp_path / "evals" / "e.json").write_text(json.dumps({"task_overrides": {"k_max": 1.0, "grasp_version": 2}}))
    assert grasp_versions(tmp_path, ("exp/runs/tsigl-s1/metrics.jsonl",)) == [1]  # recorded before versions
    assert grasp_versions(tmp_path, ("exp2/runs/tsigl-s1/metrics.jsonl",)) == [2]
    assert grasp_versions(tmp_path, ("evals/e.json",)) == [2]
    both = grasp_versions(tmp_path, ("exp/runs/tsigl-s1/metrics.jsonl", "evals/e.json"))
    assert task_label(both) == "grasps v1, v2" and task_label([]) == ""
    # the shipped results are version 1's, but for the stress claim, whose skill-2 set is version 2's
    rows = {x.key: x.task for x in claims(REPO / "reference-results") if x.sources}
    # (skill 2 of tsigl-safe's revision 2, skill 3 of its revision 3, on skill 3's task revision 2 where skill 2
    # has one revision), and tsigl-safe's rows name their revision
    assert rows.pop("safe-stress") == "grasps v2; task r1, r2; tsigl-safe r2, tsigl-safe r3"
    assert {rows.pop(k) for k in ("safe-training", "skill2-learnt-vs-best-fixed-tsigl-safe",
                                  "skill3-learnt-vs-best-fixed-tsigl-safe")} == {"grasps v1; tsigl-safe r1"}
    assert set(rows.values()) == {"grasps v1"}


def test_a_newer_grasp_versions_experiment_wins_over_more_seeds_of_an_older_one(tmp_path):
    import json

    from tsigl.experiments.claims import Results

    def experiment(name, version, seeds):
        d = tmp_path / name
        for seed in seeds:
            run = d / "runs" / f"tsigl-s{seed}"
            run.mkdir(parents=True)
            task = {"f_d": 400.0} if version is None else {"grasp_version": version, "filter": {"k_max": None}}
            (run / "config.json").write_text(json.dumps({"task": "skill2-reposition", "task_config": task}))
        (d / "summary.json").write_text(json.dumps({"experiment": "ablation-skill2", "results": {
            "tsigl": {"steps_per_env": 40000, "seeds": list(seeds)}}}))
        return d

    old = experiment("ablation-skill2-paper", None, (1, 2, 3))  # recorded before versions: version 1
    assert Results.load(tmp_path).training("ablation-skill2", 40000)[0] == old
    more = experiment("ablation-skill2-v1-more", 1, (1, 2, 3, 4))
    assert Results.load(tmp_path).training("ablation-skill2", 40000)[0] == more  # same version: more seeds
    new = experiment("ablation-skill2-v2", 2, (1,))
    assert Results.load(tmp_path).training("ablation-skill2", 40000)[0] == new
    assert Results.load(tmp_path).training("ablation-skill2", 50000) is None  # none trained that long


def test_the_stress_claim_reads_the_newest_grasp_versions_complete_set(tmp_path):
    import json

    from tsigl.experiments.claims import Results, _stress_runs

    def run(folder, method, policy, version):
        d = tmp_path / folder / f"skill3-reorient-{method}-{policy}"
        d.mkdir(parents=True)
        res = {"task": "skill3-reorient", "method": method, "policy": policy, "task_overrides": {}}
        if version is not None:
            res["grasp_version"] = version
        (d / "result.json").write_text(json.dumps(res))

    for method, policy in (("tsigl-safe", "random"), ("tsigl-safe", "bang-bang"), ("tsigl-safe", "kmax"),
                           ("tsigl", "kmax")):
        run("stress-1e6", method, policy, None)  # recorded before versions: version 1
    for policy in ("random", "bang-bang", "kmax"):
        run("stress-1e6-v2", "tsigl-safe", policy, 2)
    folder, runs = _stress_runs(Results.load(tmp_path), "skill3-reorient")
    assert folder == "stress-1e6" and len(runs) == 4  # version 2's set lacks the paper filter's K_max
    run("stress-1e6-v2", "tsigl", "kmax", 2)
    folder, runs = _stress_runs(Results.load(tmp_path), "skill3-reorient")
    assert folder == "stress-1e6-v2" and {k[0] for k in runs} == {"tsigl-safe", "tsigl"}
    assert _stress_runs(Results.load(tmp_path), "skill2-reposition")[1] == {}
    # a later revision of the skill's preset on the same grasp version wins once its set is whole
    for method, policy in (("tsigl-safe", "random"), ("tsigl-safe", "bang-bang"), ("tsigl-safe", "kmax")):
        run("stress-1e6-v2-t2", method, policy, 2)
        res = json.loads((tmp_path / "stress-1e6-v2-t2" / f"skill3-reorient-{method}-{policy}" / "result.json").read_text())
        (tmp_path / "stress-1e6-v2-t2" / f"skill3-reorient-{method}-{policy}" / "result.json").write_text(
            json.dumps({**res, "task_revision": 2}))
    assert _stress_runs(Results.load(tmp_path), "skill3-reorient")[0] == "stress-1e6-v2"  # not whole yet
    run("stress-1e6-v2-t2", "tsigl", "kmax", 2)
    d = tmp_path / "stress-1e6-v2-t2" / "skill3-reorient-tsigl-kmax" / "result.json"
    d.write_text(json.dumps({**json.loads(d.read_text()), "task_revision": 2}))
    assert _stress_runs(Results.load(tmp_path), "skill3-reorient")[0] == "stress-1e6-v2-t2"


def test_a_rows_label_names_the_task_revision_once_one_is_after_the_first(tmp_path):
    import json

    from tsigl.experiments.provenance import source_label, task_label, task_revisions

    for name, task in (("old", {"grasp_version": 2}), ("new", {"grasp_version": 2, "task_revision": 2})):
        run = tmp_path / name / "runs" / "tsigl-s1"
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"task": "skill3-reorient", "task_config": task}))
        (run / "metrics.jsonl").write_text("{}\n")
    old, new = "old/runs/tsigl-s1/metrics.jsonl", "new/runs/tsigl-s1/metrics.jsonl"
    assert task_revisions(tmp_path, (old,)) == [1] and task_revisions(tmp_path, (new,)) == [2]
    assert task_revisions(tmp_path, (old, new)) == [1, 2]
    assert source_label(tmp_path, (old,), {}) == "grasps v2"  # the first revision goes unnamed
    assert source_label(tmp_path, (new,), {}) == "grasps v2; task r2"
    assert task_label([2], ["tsigl-safe r3"], [1, 2]) == "grasps v2; task r1, r2; tsigl-safe r3"


def test_the_stress_share_carries_its_binomial_standard_error(results):
    import json
    import math

    from tsigl.experiments.claims import _rate_share

    # by hand: 0.9 of 1000 goals over 0.96 of 1200: 0.9375 x sqrt(0.1 / 900 + 0.04 / 1152) = 0.01132
    share, se = _rate_share({"goal_success_rate": 0.9, "goals_ended": 1000},
                            {"goal_success_rate": 0.96, "goals_ended": 1200})
    assert share == pytest.approx(0.9375) and se == pytest.approx(0.011321, abs=1e-6)
    # the error shrinks as the count grows, and a run that does not count its goals shows none
    assert _rate_share({"goal_success_rate": 0.9, "goals_ended": 4000},
                       {"goal_success_rate": 0.96, "goals_ended": 4800})[1] == pytest.approx(se / 2)
    assert _rate_share({"goal_success_rate": 0.9}, {"goal_success_rate": 0.96, "goals_ended": 10})[1] is None
    # in the row: the spam can's counted share, 0.92 of 500 goals over 0.98 of 600
    for f in (results / "stress-1e6").glob("skill2-reposition-*-kmax-0/result.json"):
        res = json.loads(f.read_text())
        res["objects"]["spam_can"]["goals_ended"] = 500 if res["method"] == "tsigl-safe" else 600
        f.write_text(json.dumps(res))
    row = {r.key: r for r in claims(results)}["safe-stress"]
    se = 0.92 / 0.98 * math.sqrt(0.08 / (0.92 * 500) + 0.02 / (0.98 * 600))
    assert f"skill 2 (tsigl-safe revision 1): 0 in 1,020,000, tuna 0.990, spam 0.939 ± {se:.3f}, prism 0.970" in row.ours
    assert "skill 3 (tsigl-safe revision 1): 0 in 1,020,000, tuna 0.990, spam 0.939, prism" in row.ours


def test_the_stress_claim_reads_the_newest_revision_of_tsigl_safe(tmp_path):
    import json

    from tsigl.experiments.claims import Results, _stress_runs

    def run(folder, method, policy, revision):
        d = tmp_path / folder / f"skill2-reposition-{method}-{policy}"
        d.mkdir(parents=True)
        res = {"task": "skill2-reposition", "method": method, "policy": policy, "task_overrides": {},
               "grasp_version": 2}
        if revision is not None:
            res["method_revision"] = revision
        (d / "result.json").write_text(json.dumps(res))

    for folder, revision in (("stress-1e6-v2", None), ("stress-1e6-v2-r2", 2)):
        for policy in ("random", "bang-bang", "kmax"):
            run(folder, "tsigl-safe", policy, revision)
        run(folder, "tsigl", "kmax", None)
    folder, runs = _stress_runs(Results.load(tmp_path), "skill2-reposition")
    assert folder == "stress-1e6-v2-r2" and runs[("tsigl-safe", "random")][1]["method_revision"] == 2
    # a folder whose tsigl-safe runs mix two definitions is no whole set, however new
    run("stress-1e6-v3-mixed", "tsigl-safe", "random", 3)
    for policy in ("bang-bang", "kmax"):
        run("stress-1e6-v3-mixed", "tsigl-safe", policy, 2)
    run("stress-1e6-v3-mixed", "tsigl", "kmax", None)
    assert _stress_runs(Results.load(tmp_path), "skill2-reposition")[0] == "stress-1e6-v2-r2"


def test_a_rows_task_names_the_revision_of_a_method_that_has_had_two(tmp_path):
    import json

    from tsigl.experiments.provenance import method_revisions, task_label

    run = tmp_path / "safety" / "runs" / "tsigl-safe-s1"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"method": "tsigl-safe", "task_config": {"grasp_version": 2}}))
    (run / "metrics.jsonl").write_text("")
    (tmp_path / "stress.json").write_text(json.dumps({"method": "tsigl-safe", "method_revision": 2}))
    (tmp_path / "paper.json").write_text(json.dumps({"method": "tsigl"}))
    sources = ("safety/runs/tsigl-safe-s1/metrics.jsonl", "stress.json", "paper.json", "missing.json")
    # the run's config.json names no revision (written before them): 1; tsigl never changed, so it is not named
    assert method_revisions(tmp_path, sources, {"tsigl-safe": 2}) == ["tsigl-safe r1", "tsigl-safe r2"]
    assert method_revisions(tmp_path, sources, {}) == []
    assert task_label([2], ["tsigl-safe r2"]) == "grasps v2; tsigl-safe r2"
    assert task_label([1, 2]) == "grasps v1, v2" and task_label([]) == ""
