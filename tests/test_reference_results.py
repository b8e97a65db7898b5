"""The results shipped in reference-results/ agree with their raw data, and this code still reads them."""

import json
from pathlib import Path

import pytest
import torch

from tsigl.experiments.catalog import EXPERIMENTS as CATALOG
from tsigl.experiments.runner import WINDOW, _window_mean
from tsigl.jsonio import read_jsonl
from tsigl.rl.train import policy_digest
from tsigl.experiments.report import build_report

ROOT = Path(__file__).resolve().parents[1] / "reference-results"
#: experiment kinds that may ship without training runs of their own: skill 1 trains nothing, and a step
#: response can reuse a shipped policy (--runs)
UNTRAINED_KINDS = ("grasp", "step")
EXPERIMENTS = sorted(d for d in ROOT.iterdir() if (d / "archive.json").is_file()) if ROOT.is_dir() else []


def test_reference_results_are_shipped():
    assert EXPERIMENTS, f"no archived experiment under {ROOT}"


@pytest.mark.parametrize("exp", EXPERIMENTS, ids=lambda d: d.name)
def test_tables_agree_with_the_runs_raw_data(exp):
    record = json.loads((exp / "archive.json").read_text())
    assert record["experiment"] == json.loads((exp / "meta.json").read_text())["experiment"]
    if CATALOG[record["experiment"]].kind in UNTRAINED_KINDS and not record["runs"]:
        assert not record.get("unfinished"), exp.name
        summary = json.loads((exp / "summary.json").read_text())
        assert summary["experiment"] == record["experiment"] and summary["results"], exp.name
        return
    assert record["runs"] or record.get("unfinished"), f"{exp.name}: an archive without runs"
    for key, info in record.get("unfinished", {}).items():  # kept whole, to resume
        run = exp / "runs" / key
        ck = torch.load(run / info["checkpoint"], weights_only=False)
        assert ck["iter"] + 1 == info["iterations_done"] and "optimizer_state_dict" in ck, key
        assert len(read_jsonl(run / "metrics.jsonl")) >= info["iterations_done"], key
    if not (exp / "summary.json").exists():
        assert not record["runs"], f"{exp.name}: finished runs but no summary.json"
        return
    summary = json.loads((exp / "summary.json").read_text())
    assert summary["experiment"] == record["experiment"]
    by_method: dict[str, dict[int, list[dict]]] = {}
    for key, info in record["runs"].items():
        run = exp / "runs" / key
        cfg, rows = json.loads((run / "config.json").read_text()), read_jsonl(run / "metrics.jsonl")
        rs = json.loads((run / "run_summary.json").read_text())
        # a finished run: every iteration logged once, in order, and the summary is its last line
        assert [r["iteration"] for r in rows] == list(range(cfg["iterations"])), key
        assert rs["consecutive_successes_ema"] == rows[-1]["consecutive_successes_ema"], key
        assert rs["drops_total"] == rows[-1]["drops_total"] and rs["iterations"] == len(rows), key
        assert policy_digest(run / info["checkpoint"]) == info["policy_sha256"], key
        by_method.setdefault(cfg["method"], {})[cfg["seed"]] = rows
    # the experiment's table: one entry per archived run, with that run's figures
    for method, res in summary["results"].items():
        runs = by_method.pop(method)
        assert res["seeds"] == sorted(runs), method
        assert res["final_ema_per_seed"] == [runs[s][-1]["consecutive_successes_ema"] for s in res["seeds"]]
        assert res["drops_per_seed"] == [runs[s][-1]["drops_total"] for s in res["seeds"]]
        if f"last{WINDOW}_ema_per_seed" in res:
            assert res[f"last{WINDOW}_ema_per_seed"] == pytest.approx([_window_mean(runs[s]) for s in res["seeds"]])
    assert not by_method, f"{exp.name}: archived runs missing from summary.json: {sorted(by_method)}"


def test_the_report_builds_from_the_reference_results(tmp_path):
    # every archive with tables is reported, even one archived while a later call trained in its source
    with_tables = [d for d in EXPERIMENTS if (d / "summary.json").exists()]
    rep = build_report(ROOT, tmp_path / "report")
    assert sorted(rep["experiments"]) == sorted(json.loads((d / "meta.json").read_text())["experiment"]
                                                for d in with_tables)
    md = (tmp_path / "report" / "README.md").read_text()
    for d in with_tables:
        assert json.loads((d / "summary.json").read_text())["command"] in md


def _archived_policies() -> dict[str, str]:
    """Each shipped policy's digest, keyed by its path here and by its path in the archive's source folder."""
    out = {}
    for exp in EXPERIMENTS:
        record = json.loads((exp / "archive.json").read_text())
        for key, info in record["runs"].items():
            for base in (str(exp.relative_to(ROOT.parent)), record["source"]):
                out[f"{base}/runs/{key}/{info['checkpoint']}"] = info["policy_sha256"]
    return out


EVALS = sorted((ROOT / "evals").glob("*.json")) if (ROOT / "evals").is_dir() else []


@pytest.mark.parametrize("path", EVALS, ids=lambda p: p.name)
def test_shipped_evaluations_name_a_shipped_policy_and_hold_whole_results(path):
    # the README's deployment figures come from these files: each must point at a policy that is here
    d = json.loads(path.read_text())
    if "best_action" in d:  # a best-fixed search (tsigl best-fixed --json), not an evaluation
        from tsigl.experiments.best_fixed import pick_best

        levels = {float(a): objs for a, objs in d["levels"].items()}
        assert d["best_action"] == pick_best(levels) and d["best_gain"] == (d["best_action"] + 1) / 2 * d["k_max"]
        assert all(set(objs) == set(d["objects"]) for objs in levels.values()), path.name
        return
    if d["policy"] == "trained":
        archived = _archived_policies()
        if "policy_sha256" in d:  # named by its weights
            assert d["policy_sha256"] in archived.values(), path.name
        else:  # older files: by path, here or in the folder an archive was made from
            assert d["checkpoint"] in archived, f"{path.name}: {d['checkpoint']} is not a shipped policy"
    else:
        assert d["policy"] == "ftodg" and 0.0 <= d["ftodg_action"] <= 1.0
    assert d["objects"], path.name
    for name, r in d["objects"].items():
        assert r["unfinished_envs"] == 0 and r["goals_ended"] > 0, name  # every env ran to its first reset
        assert 0.0 <= r["mean_consecutive_successes"] <= 50.0 and r["std"] >= 0.0, name
        assert 0.0 <= r["goal_success_rate"] <= 1.0 and r["drops"] >= 0, name
