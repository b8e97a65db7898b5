"""The best-fixed baseline: its grid, its ranking, and a short real search that matches plain evaluations."""

from __future__ import annotations

import math

import pytest

from tsigl.experiments import best_fixed


def _objs(rate, mcs, drops=0, names=("cube", "cone")):
    return {o: {"goal_success_rate": rate, "mean_consecutive_successes": mcs, "drops": drops} for o in names}


def test_levels_span_zero_to_k_max_evenly():
    assert best_fixed.levels(9) == (-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0)
    assert best_fixed.levels(3) == (-1.0, 0.0, 1.0)
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ValueError, match="at least 2 levels"):
            best_fixed.levels(bad)


def test_pick_best_ranks_by_success_rate_then_successes_then_lower_gain():
    # the success rate decides, though K_max has more consecutive successes
    assert best_fixed.pick_best({-1.0: _objs(0.5, 3), 0.5: _objs(0.97, 20), 1.0: _objs(0.96, 30)}) == 0.5
    # equal rates: the consecutive successes decide
    assert best_fixed.pick_best({0.0: _objs(0.9, 10), 1.0: _objs(0.9, 12)}) == 1.0
    # an exact tie: the lower gain
    assert best_fixed.pick_best({0.25: _objs(0.9, 10), 0.75: _objs(0.9, 10)}) == 0.25
    # the mean over objects, not one object
    mixed = {"cube": {"goal_success_rate": 1.0, "mean_consecutive_successes": 50, "drops": 0},
             "cone": {"goal_success_rate": 0.5, "mean_consecutive_successes": 1, "drops": 9}}
    assert best_fixed.score(mixed) == (0.75, 25.5)
    assert best_fixed.pick_best({0.0: mixed, 1.0: _objs(0.8, 5)}) == 1.0
    with pytest.raises(ValueError, match="no evaluations"):
        best_fixed.pick_best({})
    # no goal ended on an object: rate 0 there
    assert best_fixed.score({"cube": {"goal_success_rate": None, "mean_consecutive_successes": 2, "drops": 0},
                             "cone": {"goal_success_rate": 0.8, "mean_consecutive_successes": 4, "drops": 0}}) == (0.4, 3.0)


def test_search_table_marks_the_best_and_gives_gains():
    t = best_fixed.search_table({-1.0: _objs(0.5, 3, 2), 1.0: _objs(0.9, 20, 1)}, 2000.0, 1.0)
    assert t["columns"] == ["action", "gain (K_max · (a + 1) / 2)", "cube", "cone", "mean", "drops"]
    assert t["rows"][0] == ["-1.00", "0", "0.500 / 3.0", "0.500 / 3.0", "0.500 / 3.0", "4"]
    assert t["rows"][1][:2] == ["+1.00 (best)", "2000"]


def test_a_short_search_is_the_plain_evaluations_of_its_levels():
    from tsigl.rl.evaluate import evaluate

    kw = {"envs": 2, "max_steps": 12, "seed": 3}
    res = best_fixed.search("skill2-reposition", n_levels=2, objects=("cube",), threads=1, **kw)
    assert res["objects"] == ["cube"] and res["k_max"] == 2000.0 and res["method"] == "tsigl"
    assert set(res["levels"]) == {"-1.000", "+1.000"} and res["best_action"] in (-1.0, 1.0)
    for a in (-1.0, 1.0):
        direct = evaluate(None, policy="ftodg", task="skill2-reposition", objects=("cube",), ftodg_action=a,
                          threads=1, **kw)["objects"]["cube"]
        got = res["levels"][f"{a:+.3f}"]["cube"]
        assert got["drops"] == direct["drops"] and got["goals_ended"] == direct["goals_ended"]
        assert math.isclose(got["mean_consecutive_successes"], direct["mean_consecutive_successes"])
    assert res["best_action"] == best_fixed.pick_best({a: res["levels"][f"{a:+.3f}"] for a in (-1.0, 1.0)})
    assert res["best_gain"] == (res["best_action"] + 1) / 2 * 2000.0
    md = best_fixed.markdown(res).splitlines()
    assert md[2] == "| action | gain (K_max · (a + 1) / 2) | cube | mean | drops |" and len(md) == 8
    assert md[-1] == f"Best: action {res['best_action']:+.2f}, gain {res['best_gain']:g} (K_max 2000)."


def test_bad_input_gives_one_line_errors(tsigl_cli):
    with pytest.raises(ValueError, match="has none"):
        best_fixed.search("skill3-reorient", method="e2e")
    with pytest.raises(ValueError, match="has none"):
        best_fixed.search("skill1-grasp")
    with pytest.raises(ValueError, match="envs must be a positive integer"):
        best_fixed.search("skill2-reposition", envs=0)
    for args, msg in ((["--task", "nope"], "unknown task 'nope'"), (["--method", "nope"], "unknown method 'nope'"),
                      (["--levels", "1"], "at least 2 levels"), (["--objects", "teapot"], "teapot"),
                      (["--envs", "0"], "--envs must be a positive integer")):
        code, _, err = tsigl_cli("best-fixed", *args, "--no-progress")
        err = err.strip()
        assert code == 2 and err.startswith("error: ") and msg in err, (args, err)
        assert "Traceback" not in err and len(err.splitlines()) == 1, (args, err)
