"""``tsigl stress`` and the drop forensics.

The policies give the actions they promise (constants, a uniform draw every step, bang-bang switching at
random times); bad input gets one line and exit code 2; the classifier names the cause that hand-built
evidence shows; a seeded stress run counts the drops that the evaluation counts for the same setup, is
repeatable, its replay of each drop reproduces it exactly, and its counterfactual rerun drops again with
the goal step and not without it.
"""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tsigl.experiments import forensics as FX
from tsigl.experiments.stress import (
    BANG_BANG_SWITCH_P,
    BangBangPolicy,
    make_policy,
    parse_policy,
    stress,
)
from tsigl.rl.evaluate import evaluate
from tsigl.tasks.registry import make_task

# The physics of the seeded runs, pinned so that a change of the task's defaults cannot move the drop: a
# 2 ms step with the noslip solver's 10 iterations (the hand model's own settings)
PHYSICS = {"physics_dt": 0.002, "noslip_iterations": 10}
#: the task of grasp version 1, whose seeded cases these tests pinned
VERSION_1 = {"grasp_version": 1, "goal_pos_range": (0.004, 0.004, 0.002)}
# the setup of the seeded runs: 4 envs on the mustard bottle at K_max drop once in 50 steps at seed 0
SEEDED = {"task": "skill2-reposition", "method": "tsigl", "policy": "kmax", "objects": "mustard_bottle",
          "envs": 4, "steps": 50, "seed": 0, "threads": 1, **PHYSICS, **VERSION_1}


# ---- policies -----------------------------------------------------------------------------------------
def _fake_task(n=5, d=9):
    return SimpleNamespace(n=n, num_actions=d)


@pytest.mark.parametrize("name, value", [("kmax", 1.0), ("mid", 0.0), ("zero", -1.0)])
def test_constant_policies(name, value):
    pol = make_policy(name, _fake_task())
    for _ in range(3):
        a = pol(None)
        assert a.shape == (5, 9) and np.all(a == value)
    a[:] = 7.0  # the caller owns what it gets
    assert np.all(pol(None) == value)


def test_random_policy_redraws_uniformly_every_step():
    pol = make_policy("random", _fake_task(64, 24), seed=3)
    draws = np.stack([pol(None) for _ in range(50)])
    assert draws.shape == (50, 64, 24)
    assert draws.min() >= -1.0 and draws.max() <= 1.0
    assert not np.any(draws[1:] == draws[:-1])  # every element redrawn at every step
    assert abs(draws.mean()) < 0.02 and abs(draws.var() - 1 / 3) < 0.01  # U(-1, 1): mean 0, variance 1/3
    again = make_policy("random", _fake_task(64, 24), seed=3)
    assert np.array_equal(again(None), draws[0])


def test_bang_bang_switches_each_element_at_random_times():
    pol = make_policy("bang-bang", _fake_task(32, 24), seed=1)
    assert isinstance(pol, BangBangPolicy)
    a = np.stack([pol(None) for _ in range(400)])
    assert set(np.unique(a)) == {-1.0, 1.0}
    flips = a[1:] != a[:-1]
    assert abs(flips.mean() - BANG_BANG_SWITCH_P) < 0.01
    assert flips.any(0).all()  # every element switches
    per_step = flips.reshape(399, -1)
    assert not np.any(per_step.all(1))  # never all together: the times are per element
    with pytest.raises(ValueError, match="switch_p"):
        BangBangPolicy(2, 2, np.random.default_rng(0), switch_p=0.0)


def test_parse_policy(tmp_path):
    assert parse_policy("kmax") == ("kmax", None)
    with pytest.raises(ValueError, match="unknown policy 'max'; valid policies: random, bang-bang, kmax, mid, "
                                         "zero, run:PATH, sample:PATH"):
        parse_policy("max")
    with pytest.raises(FileNotFoundError, match="no trained run at"):
        parse_policy(f"run:{tmp_path}")
    (tmp_path / "config.json").write_text(json.dumps({"task": "skill2-reposition", "method": "tsigl"}))
    assert parse_policy(f"run:{tmp_path}") == ("run", tmp_path)
    assert parse_policy(f"sample:{tmp_path}") == ("sample", tmp_path)
    with pytest.raises(FileNotFoundError, match="no trained run at ''"):
        parse_policy("sample:")


def test_a_sampled_run_policy_scatters_about_its_deterministic_actions_and_repeats(tiny_run):
    """sample:PATH steps the envs with the actions PPO trains on: the deterministic mean plus the policy's
    noise (std 1.0 after two tiny iterations), the same samples for the same seed, others for another."""
    task = make_task("skill2-reposition", n_envs=4, threads=1, objects=("cube",), seed=1)
    obs = task.reset()
    mean = make_policy(f"run:{tiny_run}", task)(obs)
    rng = torch.get_rng_state()
    a = make_policy(f"sample:{tiny_run}", task, seed=3)
    first, second = a(obs), a(obs)
    assert torch.equal(torch.get_rng_state(), rng)  # the caller's generator is left alone
    np.testing.assert_array_equal(first, make_policy(f"sample:{tiny_run}", task, seed=3)(obs))
    assert not np.array_equal(first, second)  # a new draw every step
    assert not np.array_equal(first, make_policy(f"sample:{tiny_run}", task, seed=4)(obs))
    noise = np.concatenate([first - mean, second - mean])
    assert 0.6 < noise.std() < 1.4 and abs(noise.mean()) < 0.3


# ---- command line -------------------------------------------------------------------------------------
def test_cli_bad_input_gets_one_line(tmp_path, tsigl_cli):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"task": "skill3-reorient", "method": "tsigl"}))
    cases = [
        (["--policy", "nope"], "unknown policy 'nope'; valid policies: random, bang-bang, kmax, mid, zero, run:PATH, "
                               "sample:PATH"),
        (["--policy", f"sample:{tmp_path / 'nope'}"], f"no trained run at '{tmp_path / 'nope'}' (config.json missing)"),
        (["--task", "skill9"], "unknown task 'skill9'; valid tasks: skill1-grasp, skill2-reposition, "
                               "skill3-reorient, skill3-reorient-easy"),
        (["--method", "soft9"], "unknown method 'soft9'; valid methods: tsigl, tsigl-friction, tsigl-safe, soft1, "
                                "soft2, soft3, e2e, e2e-nograv"),
        (["--method", "e2e"], "method 'e2e' does not fit task 'skill2-reposition'; valid methods for it: tsigl, "
                              "tsigl-friction, tsigl-safe, soft1, soft2, soft3 ('e2e' fits skill3-reorient, "
                              "skill3-reorient-easy)"),
        (["--envs", "0"], "--envs must be a positive integer, got 0"),
        (["--steps", "-3"], "--steps must be a positive integer, got -3"),
        (["--threads", "-1"], "--threads must be >= 0, got -1"),
        (["--objects", "banana"], None),
        (["--set", "method=soft1"], None),
        (["--set", "nope=1"], None),
        (["--set", "threads=2"], "task setting 'threads' cannot be overridden here: use --threads"),
        (["--policy", f"run:{tmp_path / 'nope'}"], f"no trained run at '{tmp_path / 'nope'}' (config.json missing)"),
        (["--policy", f"run:{run}"], f"run '{run}' was trained on 'skill3-reorient', whose observations do not fit "
                                     "task 'skill2-reposition'"),
    ]
    for args, message in cases:
        code, out, err = tsigl_cli("stress", "--threads", "1", "--no-progress", *args)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (args, err)
        if message is not None:
            assert lines[0] == f"error: {message}"
        assert out == ""


# ---- classifier on hand-built evidence ----------------------------------------------------------------
def _evidence(T=100, F=3, substeps=25):
    """A grasp that holds: every finger at 5 N, half-way into its friction cone, nothing moving."""
    c = np.arange(T) // substeps
    return {"fingers": ["th", "ff", "mf"][:F], "dt": 0.002, "control": c.tolist(),
            "filter_step": (np.arange(T) % substeps == 0).tolist(), "window_truncated": False,
            "normal": np.full((T, F), 5.0), "ratio": np.full((T, F), 0.5), "slip_speed": np.zeros((T, F)),
            "cmd_ratio": np.full((T, F), 0.5), "saturated": np.zeros((T, F), bool),
            "at_limit": np.zeros((T, F), bool), "pivot_rate": np.zeros(T), "pivot_align": np.zeros(T),
            "band_p": np.full((T, F), 10.0), "f_min": 4.0, "f_max": 25.0, "eps": np.zeros(c[-1] + 1),
            "goal_age": (np.arange(c[-1] + 1) + 20).tolist(), "reset_age": (np.arange(c[-1] + 1) + 20).tolist()}


def test_a_held_grasp_is_unexplained():
    res = FX.classify(_evidence())
    assert res == {"primary": "unexplained", "primary_finger": None, "flags": {}, "contact_lost": None}


def test_tangential_over_friction_is_slip_at_that_finger():
    ev = _evidence()
    ev["ratio"][60:, 1] = 1.0  # ff on its cone and sliding from step 60
    ev["slip_speed"][60:, 1] = 0.02
    ev["ratio"][30:, 2] = 1.0  # mf on its cone from step 30 but not sliding: not slip
    res = FX.classify(ev)
    assert res["primary"] == "slip" and res["primary_finger"] == "ff"
    assert res["flags"]["slip"] == {"step": 60, "t": 0.08, "finger": "ff", "standing": False}


def test_a_clipped_torque_is_saturation_and_the_first_cause_is_primary():
    ev = _evidence()
    ev["ratio"][60:, 1], ev["slip_speed"][60:, 1] = 1.0, 0.02
    ev["saturated"][45:, 2] = True
    res = FX.classify(ev)
    assert res["primary"] == "torque_saturation" and res["primary_finger"] == "mf"
    assert set(res["flags"]) == {"torque_saturation", "slip"} and res["flags"]["torque_saturation"]["step"] == 45


def test_a_standing_condition_is_flagged_but_not_primary():
    ev = _evidence()
    ev["at_limit"][:, 0] = True  # the thumb sat at a joint limit all along, while the grasp held
    ev["pivot_rate"][70:], ev["pivot_align"][70:] = 3.0, 0.95
    res = FX.classify(ev)
    assert res["flags"]["joint_limit"]["standing"] and res["primary"] == "pivot"
    ev["pivot_align"][70:] = 0.5  # spinning, but not about a line through two contacts
    res = FX.classify(ev)
    assert res["primary"] == "joint_limit" and "pivot" not in res["flags"]
    ev["window_truncated"] = True  # right after a reset the window's first step is an event, not a standing one
    assert not FX.classify(ev)["flags"]["joint_limit"]["standing"]


def test_contact_lost_right_after_a_goal_or_a_reset():
    ev = _evidence()
    ev["normal"][80:, 0] = 0.0  # the thumb lets go in control step 3
    ev["goal_age"] = [30, 1, 2, 3]  # a new goal from control step 1
    res = FX.classify(ev)
    assert res["primary"] == "contact_lost_after_goal" and res["primary_finger"] == "th"
    assert res["contact_lost"] == {"step": 80, "t": 0.04, "finger": "th"}
    ev["goal_age"] = [30, 31, 32, 33]  # no new goal: the loss is recorded, but not as a goal transient
    res = FX.classify(ev)
    assert res["primary"] == "unexplained" and res["contact_lost"]["finger"] == "th"
    ev["goal_age"] = ev["reset_age"] = [1, 2, 3, 4]
    ev["window_truncated"] = True
    assert FX.classify(ev)["primary"] == "contact_lost_after_reset"


def test_band_infeasible_and_band_exit_between_filter_calls():
    ev = _evidence()
    ev["eps"][2] = 0.8
    res = FX.classify(ev)
    assert res["primary"] == "band_infeasible" and res["flags"]["band_infeasible"]["step"] == 50
    ev = _evidence()
    ev["band_p"][30:40, 1] = 3.0  # below F_min inside control step 1, whose filter call (step 25) held it
    ev["band_p"][75:, 2] = 30.0  # above F_max from control step 3's filter call on: not "between calls"
    res = FX.classify(ev)
    assert res["flags"]["band_exit"] == {"step": 30, "t": 0.14, "finger": "ff", "standing": False}
    ev["band_p"][30:40, 1] = 10.0
    assert "band_exit" not in FX.classify(ev)["flags"]


# ---- seeded runs ----------------------------------------------------------------------------------------
def test_stress_counts_the_drops_that_eval_counts_and_repeats(tmp_path):
    res = stress(**SEEDED, out=tmp_path)
    obj = res["objects"]["mustard_bottle"]
    ev = evaluate(None, policy="ftodg", task=SEEDED["task"], objects=(SEEDED["objects"],), envs=SEEDED["envs"],
                  seed=SEEDED["seed"], max_steps=SEEDED["steps"], ftodg_action=1.0, threads=1, **PHYSICS,
                  **VERSION_1)
    e = ev["objects"]["mustard_bottle"]
    assert e["unfinished_envs"] > 0  # eval ran all 50 steps, as stress does
    assert obj["drops"] == e["drops"] == 1 and obj["env_steps"] == 200
    assert obj["goals_ended"] == e["goals_ended"] and obj["goal_success_rate"] == e["goal_success_rate"]
    # split by the goal's size as eval splits it, every ended goal in one quarter
    assert obj["goal_success_by_size"] == e["goal_success_by_size"]
    assert sum(b["goals"] for b in obj["goal_success_by_size"]) == obj["goals_ended"] > 0
    # and by the cached grasp each env holds: every env, goal and drop in one grasp's entry
    grasps = obj["goal_success_by_grasp"]
    assert sum(g["envs"] for g in grasps) == SEEDED["envs"] and sum(g["goals"] for g in grasps) == obj["goals_ended"]
    assert sum(g["drops"] for g in grasps) == obj["drops"]
    reached = sum(g["rate"] * g["goals"] for g in grasps if g["goals"])
    assert reached == pytest.approx(obj["goals_reached"])
    assert sum(obj["drops_by_cause"].values()) == 1 and obj["replay_failed"] == 0
    assert res["physics"]["physics_dt"] == 0.002 and res["physics"]["substeps"] == 25
    assert json.loads((tmp_path / "result.json").read_text()) == json.loads(json.dumps(res))
    lines = (tmp_path / "drops_mustard_bottle.jsonl").read_text().splitlines()
    assert len(lines) == 1
    drop = json.loads(lines[0])
    # the replay in a plain MjData reproduces the batch's states bit for bit and ends in the drop
    assert drop["replay_error"] == 0.0 and drop["reproduces_drop"] and drop["final_reach"] > drop["obj_reach"]
    assert len(drop["normal"]) == drop["control_steps"] * drop["substeps"]
    assert stress(**SEEDED, forensics=False)["objects"]["mustard_bottle"]["drops"] == 1
    again = stress(**SEEDED, out=tmp_path / "cf", counterfactual=True)
    cf = again["objects"]["mustard_bottle"].pop("counterfactual")
    assert again["objects"] == res["objects"]  # the same drops, causes and goals: the run repeats
    # rerun closed-loop from the goal step before the drop: it drops again with the step, not without it
    assert cf == {"drops": 1, "as_recorded": 1, "goal_held": 0, "goal_ramped_0.25s": 0, "goal_ramped_1s": 0}
    drop = json.loads((tmp_path / "cf" / "drops_mustard_bottle.jsonl").read_text())
    assert drop["counterfactual"]["controller_error"] < 1e-9  # the re-implemented control law is the task's


def test_recorder_leaves_the_task_as_it_was():
    from tsigl.tasks.registry import make_task, task_config

    task = make_task("skill2-reposition", config=task_config("skill2-reposition", n_envs=2, threads=1,
                                                             objects=("cube",)))
    step, control = task.sim.step, task.sim.control_fn
    rec = FX.DropRecorder(task, window=3)
    assert task.sim.step != step and task.sim.control_fn is not control
    task.reset()
    for _ in range(4):
        r = task.step(np.zeros((2, 9)))
        assert rec.after_step(r.info, r.terminated | r.truncated) == []
    assert rec.k == 4 and np.all(rec.ctrl[0] != 0)
    rec.close()
    assert task.sim.step == step and task.sim.control_fn is control
    with pytest.raises(ValueError, match="stress runs with the physics randomization on"):
        stress(**{**SEEDED, "randomize": False})
    with pytest.raises(ValueError, match="window must be a positive integer"):
        FX.DropRecorder(task, window=0)


def test_the_papers_filter_drops_where_tsigl_safe_does_not():
    """A short seeded case at the 5 ms physics without noslip (pinned, so a change of the defaults cannot
    move it): 16 envs on the mustard bottle at K_max for 120 control steps drop 3 times under the paper's
    filter and never under tsigl-safe, whose goal success stays at least as high; its filter alone (the
    grasp screen off: all four of the bottle's grasps, as the paper's filter has) drops none either."""
    kw = {"task": "skill2-reposition", "policy": "kmax", "objects": "mustard_bottle", "envs": 16, "steps": 120,
          "seed": 7, "threads": 1, "forensics": False, "physics_dt": 0.005, "noslip_iterations": 0, **VERSION_1}
    paper = stress(method="tsigl", **kw)["total"]
    safe = stress(method="tsigl-safe", **kw)["total"]
    assert paper["drops"] == 3 and safe["drops"] == 0
    assert safe["env_steps"] == paper["env_steps"] == 1920
    assert safe["goal_success_rate"] >= paper["goal_success_rate"]
    assert stress(method="tsigl-safe", grasp_screen=False, **kw)["total"]["drops"] == 0


def test_end_to_end_drops_are_recorded_and_replayed_too():
    # the joint PD has no VF target or gains: the recorder takes the task's goal and records no gains
    res = stress(task="skill3-reorient", method="e2e", policy="random", objects="cube", envs=2, steps=30, seed=1,
                 threads=1, **PHYSICS)
    obj = res["objects"]["cube"]
    assert obj["drops"] > 0 and obj["replay_failed"] == 0  # random joint targets throw the cube
    assert sum(obj["drops_by_cause"].values()) == obj["drops"]
