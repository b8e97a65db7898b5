"""The study scripts of docs/findings: gain_schedules.py's schedules and reward re-weighting, learning_study.py's table."""

from __future__ import annotations

import numpy as np
import pytest
from tests.scripts import load_script

from tsigl.jsonio import read_jsonl


@pytest.fixture(scope="module")
def gs():
    return load_script("docs/findings/gain_schedules.py")


def test_parse_schedule_matches_the_hand_written_ones(gs):
    e = np.array([[0.0005, 0.0015, 0.003]])
    np.testing.assert_allclose(gs.parse_schedule("const 1500")(e), [[1500, 1500, 1500]])
    np.testing.assert_allclose(gs.parse_schedule("far-near 2000 1000 1mm")(e), [[1000, 2000, 2000]])
    # linear 1000 -> 2000 over 2 mm: 0.5 mm -> 1250, 1.5 mm -> 1750, beyond 2 mm -> 2000
    np.testing.assert_allclose(gs.parse_schedule("linear 1000 2000 2mm")(e), [[1250, 1750, 2000]])
    for bad in ("const", "const x", "far-near 1 2 3", "ramp 1 2 1mm", ""):
        with pytest.raises(ValueError, match="bad schedule"):
            gs.parse_schedule(bad)


def test_reward_per_step_is_linear_in_the_weights(gs):
    row = {"objects": {"a": {"per_step": {"abs_error_m": 0.004, "within_delta": 2.0, "successes": 0.01}},
                       "b": {"per_step": {"abs_error_m": 0.002, "within_delta": 3.0, "successes": 0.03}}}}
    # mean over objects of -50*e + 0.1*m + 25*s: a = -0.2 + 0.2 + 0.25 = 0.25, b = -0.1 + 0.3 + 0.75 = 0.95
    assert gs.reward_per_step(row, -50.0, 0.1, 25.0) == pytest.approx(0.6)
    assert gs.reward_per_step(row, 0.0, 0.0, 25.0) == pytest.approx(0.5)


def test_weightings_table_names_the_row_with_most_reward(gs):
    def row(rate, e, m, s):
        return {"mean_rate": rate, "objects": {"x": {"per_step": {"abs_error_m": e, "within_delta": m, "successes": s}}}}
    # "fast" succeeds more; "calm" has more components within δ: r_maintain = 1 without r_success favours calm
    res = {"schedules": {"fast": row(0.99, 0.002, 1.0, 0.02), "calm": row(0.90, 0.003, 2.5, 0.01)}}
    lines = {tuple(c.strip() for c in ln.strip("|").split("|")[:3]): ln for ln in gs.weightings_table(res).splitlines()
             if ln.startswith("| ") and not ln.startswith("| λ")}
    assert "| calm |" in lines[("0", "1", "0")] and lines[("0", "1", "0")].endswith("| 2 |")
    assert "| fast |" in lines[("0", "0", "25")] and lines[("0", "0", "25")].endswith("| 1 |")


def test_recorded_terms_rebuild_the_task_reward(gs, monkeypatch):
    """The raw terms times the task's weights give back the reward the env logged, on a short real run."""
    from tsigl.rl.vecenv import TsiglVecEnv

    totals = []
    step = TsiglVecEnv.step

    def spy(self, actions):
        out = step(self, actions)
        totals.append(float(out[1].mean()))
        return out

    monkeypatch.setattr(TsiglVecEnv, "step", spy)
    out = gs.run(gs.parse_schedule("const 1500"), "cube", "tsigl", 2000.0, envs=2, steps=12, seed=3)
    q = out["per_step"]
    rebuilt = -50.0 * q["abs_error_m"] + 0.1 * q["within_delta"] + 25.0 * q["successes"]
    assert rebuilt == pytest.approx(np.mean(totals), rel=1e-5, abs=1e-7)
    # three axes, so at most 3 components within δ per step (float32 logs)
    assert q["abs_error_m"] > 0 and 0 <= q["within_delta"] <= 3 + 1e-5


def test_learning_study_table_is_the_shipped_runs():
    """The shipped table of docs/findings/learning-study.md is what the script computes from the shipped runs."""
    ls = load_script("docs/findings/learning_study.py")
    lines, curves = ls.study()
    assert "\n".join(lines) + "\n" == ls.TABLE.read_text()
    # a hand check of one row: the λ = 0 run's drops and std come from its metrics.jsonl
    rows = read_jsonl(ls.ROOT / "studies" / "safe-nolambda-s1" / "metrics.jsonl")
    row = next(ln for ln in lines if "λ = 0" in ln)
    assert f"| {rows[249]['drops_total']} | {rows[0]['action_std']:.2f} → {rows[249]['action_std']:.2f} |" in row
    assert all(len(c["steps"]) == 250 and c["steps"][-1] == 4000 for c in curves.values())


def test_stress_table_lists_a_trained_runs_policy_by_its_folder(tmp_path):
    """A sample:RUN stress is a policy row of its own, after the generated policies, and not in their sum."""
    import json

    st = load_script("benchmarks/stress_table.py")

    def result(policy, drops, overrides):
        obj = {"drops": drops, "goals_reached": 9, "goals_ended": 10, "goal_success_rate": 0.9}
        return {"task": "skill2-reposition", "method": "tsigl-safe", "policy": policy, "envs": 2, "steps": 5,
                "seed": 1, "task_overrides": overrides, "objects": {"cube": obj},
                "total": {"env_steps": 10, "drops": drops, "goals_reached": 9, "goals_ended": 10,
                          "goal_success_rate": 0.9, "drops_by_cause": {"slip": drops} if drops else {}},
                "physics": {"physics_dt": 0.002, "noslip_iterations": 10}}

    for name, r in {"a": result("sample:some/where/my-run", 3, {"k_max": 8000.0}),
                    "b": result("bang-bang", 0, {"k_max": 8000.0}), "c": result("random", 1, {"k_max": 8000.0})}.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "result.json").write_text(json.dumps(r))
    rows = st.table(st.load(tmp_path), "skill2-reposition").splitlines()
    assert rows[2].startswith("| `tsigl-safe`, k_max=8000 | random | 2 × 5 | 10 | **1** | cube 1 | 0.900 |")
    assert rows[3].startswith("| `tsigl-safe`, k_max=8000 | bang-bang | 2 × 5 | 10 | **0** | – | 0.900 |")
    assert rows[4].startswith("| `tsigl-safe`, k_max=8000 | sampled from `my-run` | 2 × 5 | 10 | **3** | cube 3 |")
    # the sum is over the generated policies only: a trained run's is not a probe of the action space
    assert rows[5].startswith("| `tsigl-safe`, k_max=8000 | all 2 | | 20 | **1** |") and len(rows) == 6
    assert st._policy_shown("run:x/y") == "deterministic `y`"


def test_stress_table_names_a_later_revision_and_takes_it_for_the_goal_rate_ratio(tmp_path):
    import json

    st = load_script("benchmarks/stress_table.py")

    def result(method, rate, revision=None):
        obj = {"drops": 0, "goals_reached": 9, "goals_ended": 10, "goal_success_rate": rate}
        r = {"task": "skill2-reposition", "method": method, "policy": "kmax", "envs": 2, "steps": 5, "seed": 1,
             "task_overrides": {}, "objects": {"spam_can": obj},
             "total": {"env_steps": 10, "drops": 0, "goals_reached": 9, "goals_ended": 10, "goal_success_rate": rate,
                       "drops_by_cause": {}}}
        return {**r, "method_revision": revision} if revision else r

    for name, r in {"safe": result("tsigl-safe", 0.8, 2), "paper": result("tsigl", 0.5)}.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "result.json").write_text(json.dumps(r))
    results = st.load(tmp_path)
    assert st.table(results, "skill2-reposition").splitlines()[2].startswith("| `tsigl-safe`, revision 2 | kmax |")
    assert "| spam_can | 0.800 | 0.500 | 1.600 |" in st.ratios(results, "skill2-reposition")


def test_workspace_versions_table_from_the_shipped_results():
    import json
    from pathlib import Path

    wv = load_script("docs/findings/workspace_versions.py")
    root = Path("reference-results/studies/workspace")
    old, new = (json.loads((root / f).read_text()) for f in ("v1-skill2.json", "v2-skill2.json"))
    text = wv.table(old, new)
    rows = [line for line in text.splitlines()[2:] if line.startswith("| ")]
    assert len(rows) == 8 and "2.23 → 11.6" in text  # the cube's reach towards the fingers
    for line in rows:  # the smallest median reach of every object grew
        before, after = (float(v) for v in line.split("|")[8].split("→"))
        assert after > 2 * before
    with pytest.raises(ValueError, match="different things"):
        wv.table(old, {**new, "unit": "rad"})


def test_grasp_layout_search_refuses_bad_arguments(monkeypatch, capsys):
    mod = load_script("docs/findings/grasp_layout_search.py")
    for argv, message in ((["--angles", "90,230"], "3 or 4 numbers"),
                          (["--angles", "90,230,310", "--offset", "0,1"], "--offset needs 3")):
        monkeypatch.setattr("sys.argv", ["grasp_layout_search.py", *argv])
        with pytest.raises(SystemExit, match=message):
            mod.main()


def test_drop_timing_from_the_shipped_drops_of_the_paper_filter_at_k_max(capsys):
    import json
    from pathlib import Path

    dt = load_script("docs/findings/drop_timing.py")
    folder = Path("reference-results/stress-1e6-v2/skill2-reposition-tsigl-kmax")
    res, drops = dt.load(folder)
    out = dt.summary(res, drops)
    # the drop records agree with the run's own counts
    assert out["drops"] == res["total"]["drops"] == 178
    assert out["primary"] == {k: v for k, v in res["total"]["drops_by_cause"].items() if v}
    assert sum(out["steps_since_goal"].values()) == 178 and out[f"within_{dt.SOON}_steps_of_a_goal"] == 174
    # the drops follow larger goal steps than the task draws: their median above the task's upper quartile
    assert out["goal_jump_mm_quartiles"][1] > out["task_step_quartiles_mm"][2]
    assert out["task_step_quartiles_mm"][1] == 12.6  # the task's median step, as `tsigl goals` prints it
    dt.main([str(folder)])
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(out))
    with pytest.raises(SystemExit, match="no result.json"):
        dt.main([str(folder.parent)])


def test_kmax_goal_loss_passes_settings_the_method_fixes_and_reports_both_splits():
    """The study sets what tsigl-safe fixes (the goal ramp), which `tsigl stress --set` refuses: the stress run
    records it; and it gives that run's splits by grasp and by goal size."""
    kl = load_script("docs/findings/kmax_goal_loss.py")
    kw = dict(envs=8, steps=150, seed=3)
    own = kl.loss("skill2-reposition", "cube", "tsigl-safe", overrides={}, **kw)
    off = kl.loss("skill2-reposition", "cube", "tsigl-safe", overrides={"goal_ramp_speed": 0.0}, **kw)
    for out in (own, off):
        assert out["goals_ended"] > 0
        assert sum(g["goals"] for g in out["goal_success_by_grasp"]) == out["goals_ended"]
        assert sum(b["goals"] for b in out["goal_success_by_size"]) == out["goals_ended"]
    assert own["settings"] == {} and off["settings"] == {"goal_ramp_speed": 0.0}
    assert kl._typed("1600,400,400") == (1600.0, 400.0, 400.0) and kl._typed("true") is True
    assert kl.main(["--object", "cube", "--set", "bad"]) == 2


def test_edge_contact_use_reads_real_contacts_inside_their_cone():
    """The real contact forces lie in MuJoCo's friction cone (ratio <= 1), the grasp holds the object
    (every finger touches in the first steps), and the model ratios are read for every step and env."""
    ec = load_script("docs/findings/edge_contact_use.py")
    use = ec.contact_use("skill2-reposition", "cube", "tsigl", "+x", distance=0.004)
    T, N, F = use["real"].shape
    assert F == 3 and N >= 1 and T > 10 and use["disp_mm"].shape == (T, N)
    assert use["disp_mm"][-1].max() == pytest.approx(4.0, abs=0.5)  # the ramp's end, mm
    assert (use["real"] >= 0).all() and use["real"].max() <= 1.0 + 1e-6
    assert (use["real"][:3] > 0).all()  # all three tips in contact at the start
    for m in ec.MODELS:
        assert use[m].shape == (T, N, F) and np.isfinite(use[m]).all() and (use[m] >= 0).all()
    assert "| 0-1 |" in ec.table(use)
    assert ec.main(["--object", "cube", "--direction", "up"]) == 2
