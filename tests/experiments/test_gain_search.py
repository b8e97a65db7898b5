"""The gain-policy searches: the schedule's formula, the cross-entropy method, the paired verdict, a real
evaluation of the policies against plain evaluations, and a whole study (on a made-up evaluator) that resumes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from tsigl.experiments import gain_search as gs


def test_schedule_levels_are_the_formula_by_hand():
    p = gs.ScheduledGains(near=0.2, far=0.8, d0=1.0, width=0.5)
    delta = 0.0025
    err = np.array([[0.0, delta, -3 * delta]])
    got = p.levels_at(err, delta)[0]
    sig = lambda z: 1 / (1 + math.exp(-z))  # noqa: E731
    assert got == pytest.approx([0.2 + 0.6 * sig(-2.0), 0.5, 0.2 + 0.6 * sig(4.0)])
    # the error's sign does not matter, only its size along the axis
    assert p.levels_at(-err, delta) == pytest.approx(p.levels_at(err, delta))
    for bad in ((1.2, 0.5, 1.0, 0.5), (0.5, 0.5, 5.0, 0.5), (0.5, 0.5, 1.0, 0.0), (float("nan"), 0.5, 1.0, 0.5)):
        with pytest.raises(ValueError, match="scheduled gains need"):
            gs.ScheduledGains(*bad)
    assert gs.ScheduledGains.from_vector(np.array([2.0, -1.0, 9.0, 0.0])).vector() == pytest.approx([1, 0, 4, 0.1])


class _Env:
    """What a policy reads of an env: its size, action count and the task's goal errors, skill 2 (3 gains)."""

    def __init__(self, err, fingers=3, gains=3, delta=0.0025):
        self.num_envs, self.num_actions = len(err), fingers * gains

        class Cfg:
            gains_per_finger = gains
            goals = type("Goals", (), {"delta": delta})
        self.task = type("T", (), {"err": np.asarray(err, float), "config": Cfg})()


def test_policies_act_as_their_levels_say():
    env = _Env([[0.0, 0.0025, 0.01], [0.01, 0.0, 0.0]])
    c = gs.ConstantGains.from_vector(np.linspace(0, 1, 9), 3, 3)
    a = c.make_act(env)(None)
    assert a.shape == (2, 9) and torch.allclose(a[1], torch.tensor(2 * np.linspace(0, 1, 9) - 1, dtype=torch.float32))
    s = gs.ScheduledGains(0.0, 1.0, 1.0, 0.5)
    a = s.make_act(env)(None).numpy()
    want = 2 * s.levels_at(env.task.err, 0.0025) - 1  # (2, 3): one level per axis, the same for every finger
    assert a.shape == (2, 9) and np.allclose(a, np.tile(want, (1, 3)), atol=1e-6)
    # skill 3: six gains per finger, O_n on x, y, z then O_t on x, y, z, both following the axis's error
    env3 = _Env([[0.0, 0.1, 0.3]], fingers=4, gains=6, delta=0.1)
    a3 = s.make_act(env3)(None).numpy()[0].reshape(4, 6)
    lv = 2 * s.levels_at(env3.task.err, 0.1)[0] - 1
    assert np.allclose(a3, np.tile(np.concatenate([lv, lv]), (4, 1)), atol=1e-6)
    with pytest.raises(ValueError, match="has 3 x 2 levels; the task has 9 gains"):
        gs.ConstantGains.uniform(0.5, 3, 2).make_act(env)


def test_cross_entropy_finds_the_optimum_of_a_known_function_and_keeps_its_start():
    target = np.array([0.7, 0.2, 0.9])
    f = lambda x: -float(np.sum((x - target) ** 2))  # noqa: E731
    hist = gs.cross_entropy(f, np.full(3, 0.5), np.full(3, 0.3), np.zeros(3), np.ones(3), population=16,
                            generations=8, elites=4, rng=np.random.default_rng(0))
    assert len(hist) == 128 and np.allclose(hist[0][0], 0.5)  # the first candidate is the start itself
    best = max(hist, key=lambda h: h[1])[0]
    assert np.abs(best - target).max() < 0.05
    assert all(np.all((x >= 0) & (x <= 1)) for x, _ in hist)  # clipped to the box
    with pytest.raises(ValueError, match="elites"):
        gs.cross_entropy(f, np.zeros(3), np.ones(3), np.zeros(3), np.ones(3), 4, 1, 5, np.random.default_rng(0))


def test_paired_verdict_by_hand():
    v = gs.paired_verdict([0.90, 0.92, 0.91, 0.93], [0.88, 0.90, 0.90, 0.90])
    d = np.array([0.02, 0.02, 0.01, 0.03])
    assert v["mean_difference"] == pytest.approx(0.02) and v["se"] == pytest.approx(d.std(ddof=1) / 2)
    assert v["beats"]  # 0.02 against 2 × 0.0041
    noisy = gs.paired_verdict([0.95, 0.88, 0.93, 0.90], [0.90, 0.92, 0.89, 0.91])  # mean +0.01, SE 0.02
    assert noisy["mean_difference"] == pytest.approx(0.01) and not noisy["beats"]
    assert not gs.paired_verdict([0.8, 0.8], [0.9, 0.9])["beats"]
    with pytest.raises(ValueError, match="same seeds"):
        gs.paired_verdict([0.9, 0.9], [0.9])


def test_a_uniform_policy_and_a_flat_schedule_are_the_plain_fixed_gain_evaluation():
    """A policy given as code goes through the same task as `tsigl eval --policy ftodg`: a uniform level ℓ
    and a schedule with near = far = ℓ give that evaluation's figures exactly."""
    from tsigl.rl.evaluate import evaluate, evaluate_gain_policy

    from tsigl import jsonio

    same = lambda r: json.loads(jsonio.dumps(r))  # noqa: E731  (a kept result has None where no goal ended)
    kw = {"envs": 2, "max_steps": 40, "seed": 4, "threads": 1}
    direct = evaluate(None, policy="ftodg", task="skill2-reposition", objects=("cube",), ftodg_action=0.5,
                      **kw)["objects"]["cube"]
    for p in (gs.ConstantGains.uniform(0.75, 3, 3), gs.ScheduledGains(0.75, 0.75, 1.0, 0.5)):
        got = evaluate_gain_policy(p.make_act, "skill2-reposition", ("cube",), **kw)["cube"]
        assert same(got) == same(direct), p
    # a schedule that depends on the error reads the real task's error at every step: its actions follow it
    sched, seen = gs.ScheduledGains(0.0, 1.0, 0.5, 0.1), []

    def recording(env):
        act = sched.make_act(env)

        def a(obs):
            out = act(obs)
            want = 2 * sched.levels_at(env.task.err, env.task.config.goals.delta) - 1
            seen.append((out.numpy().copy(), np.tile(want, (1, 3))))
            return out

        return a

    evaluate_gain_policy(recording, "skill2-reposition", ("cube",), **kw)
    assert len(seen) == 40 and all(np.allclose(got, want, atol=1e-6) for got, want in seen)
    acts = np.array([got for got, _ in seen])
    assert acts.min() < -0.5 and acts.max() > 0.5  # both levels used: near the goal and far from it
    with pytest.raises(ValueError, match="learns joint targets"):
        evaluate_gain_policy(gs.ConstantGains.uniform(0.5, 3, 3).make_act, "skill3-reorient", ("cube",),
                             method="e2e", threads=1)
    with pytest.raises(ValueError, match="make_act must be callable"):
        evaluate_gain_policy(None, "skill2-reposition")


def test_a_study_finds_a_better_per_finger_policy_on_a_known_landscape_and_resumes(monkeypatch, tmp_path):
    """On a made-up evaluator whose success rate peaks at other levels per finger, the per-finger search beats
    the uniform constant and says so; a resumed study evaluates nothing again and gives the same result."""
    import tsigl.rl.evaluate as ev

    best = np.array([0.9, 0.3, 0.6]).repeat(3)  # per finger, every axis alike
    calls = []

    def fake(make_act, task, objects, envs, seed, max_steps, method, **kw):
        policy = make_act.__self__
        calls.append(policy)
        if isinstance(policy, gs.ConstantGains):
            rate = 1.0 - 0.5 * float(np.mean(np.abs(policy.vector() - best)))
        else:  # a schedule: at best the uniform level 0.5's rate, less for any switch between levels
            rate = 1.0 - 0.5 * float(np.mean(np.abs(0.5 - best))) - 0.1 * abs(policy.near - policy.far)
        rate += 1e-4 * (seed % 7)  # a little seed noise, the same for every policy
        return {o: {"goal_success_rate": rate, "drops": 0, "goals_ended": 10} for o in objects}

    monkeypatch.setattr(ev, "evaluate_gain_policy", fake)
    kw = dict(population=8, generations=4, elites=2, verdict_seeds=3, levels=5, out=tmp_path / "s", threads=1)
    res = gs.study("skill2-reposition", **kw)
    # every evaluation but one: the per-finger search starts at the best uniform level, already evaluated
    assert len(calls) == 5 + 2 * 8 * 4 + 3 * 3 - 1
    assert res["best_uniform_level"] == 0.5  # of 0, .25, .5, .75, 1 the nearest to the mean 0.6
    v = res["verdicts"]["per-finger constants"]
    assert v["beats"] and v["mean_difference"] > 0.03 and res["anything_beats_uniform"]
    assert not res["verdicts"]["error schedule"]["beats"]  # never better than uniform 0.5, by construction
    assert "| per-finger constants |" in gs.markdown(res) and "a richer policy beats" in gs.markdown(res)
    n = len(calls)
    again = gs.study("skill2-reposition", resume=True, **kw)
    assert len(calls) == n and again["verdicts"] == res["verdicts"]
    assert gs.load(tmp_path / "s")["finalists"] == res["finalists"]


def test_bad_input_gives_one_line_errors(tsigl_cli, tmp_path):
    with pytest.raises(ValueError, match="has none"):
        gs.study("skill3-reorient", method="e2e")
    with pytest.raises(ValueError, match="verdict_seeds must be an integer >= 2"):
        gs.study("skill2-reposition", verdict_seeds=1)
    with pytest.raises(FileNotFoundError, match="no gain-search result"):
        gs.load(tmp_path / "nothing")
    for args, msg in ((["--task", "nope"], "unknown task 'nope'"), (["--envs", "0"], "--envs must be a positive"),
                      (["--elites", "5", "--population", "4"], "--elites (5) cannot exceed --population (4)"),
                      (["--verdict-seeds", "1"], "at least 2"), (["--set", "k_max=nan"], "k_max")):
        code, _, err = tsigl_cli("gain-search", *args, "--no-progress", "--out", str(tmp_path / "o"))
        err = err.strip()
        assert code == 2 and err.startswith("error: ") and msg in err, (args, err)
        assert "Traceback" not in err and len(err.splitlines()) == 1, (args, err)
