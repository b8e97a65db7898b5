"""RL adapters: gymnasium check_env, the rsl_rl VecEnv contract, tiny training runs, resume, evaluation."""

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

import tsigl.rl.gym_env  # noqa: F401  (registers the ids)
from tsigl import jsonio
from tsigl.cli import app
from tsigl.rl.evaluate import evaluate
from tsigl.rl.train import PPOConfig, make_runner, policy_digest, ppo_from_dict, train, write_policy_checkpoint
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task

SMALL = PPOConfig(hidden_dims=(32, 32), save_interval=2)
#: goals that end within a tiny run's 64 steps, so that its episodes end too
SHORT_GOALS = {"goal_time": 0.5, "hold_time": 0.1}


@pytest.mark.parametrize("gid", ["tsigl/Skill2Reposition-v0", "tsigl/Skill3ReorientEasy-v0"])
def test_check_env(gid):
    env = gym.make(gid)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_vector_env_autoreset_final_obs():
    ve = gym.make_vec("tsigl/Skill2Reposition-v0", num_envs=3, vectorization_mode="vector_entry_point",
                      goal_time=0.2, hold_time=0.1, threads=2)
    obs, _ = ve.reset(seed=0)
    assert obs.shape == (3, ve.unwrapped.task.obs_dim)
    seen_done = False
    for _ in range(5):
        obs, rew, term, trunc, info = ve.step(np.zeros((3, 9), np.float32))
        if (term | trunc).any():
            seen_done = True
            assert "final_obs" in info
    assert seen_done
    ve.close()


def test_vecenv_time_outs_separate_from_terminations():
    task = make_task("skill2-reposition", n_envs=4, threads=2, goal_time=0.2, hold_time=0.2, delta=1e-6)
    env = TsiglVecEnv(task)
    obs = env.get_observations()
    assert obs["policy"].shape == (4, task.obs_dim)
    outs = [env.step(torch.zeros(4, 9)) for _ in range(4)]
    dones = torch.stack([o[2] for o in outs])
    tos = torch.stack([o[3]["time_outs"] for o in outs])
    assert dones[:3].sum() == 0 and dones[3].all()  # 0.2 s = 4 control steps without a success
    assert torch.equal(tos[3].bool(), dones[3].bool())
    assert "/reward/error" in outs[0][3]["log"] and "/successes_at_reset" in outs[3][3]["log"]
    env.close()


def _assert_same_run(a, b, checkpoint):
    """Runs ``a`` and ``b`` logged the same numbers (all but timing) and end in the same weights."""
    timing = {"collect_time", "learn_time", "steps_per_s", "resumed", "resumed_episodes"}
    la, lb = ([{k: v for k, v in m.items() if k not in timing} for m in jsonio.read_jsonl(d / "metrics.jsonl")]
              for d in (a, b))
    assert sum(m["episodes"] for m in lb) > 0  # episodes ended, so their state went through the checkpoint
    assert la == lb
    for name in ("actor", "critic"):
        sa = torch.load(a / checkpoint, weights_only=False)[f"{name}_state_dict"]
        sb = torch.load(b / checkpoint, weights_only=False)[f"{name}_state_dict"]
        assert all(torch.equal(sa[k], sb[k]) for k in sb)


@pytest.mark.slow
def test_tiny_training_writes_artifacts_and_resumes(tmp_path):
    out = tmp_path / "run"
    # 4 iterations planned, interrupted after 3; checkpoint at iteration 1 (save_interval 2)
    r = train("skill2-reposition", envs=8, steps=64, seed=0, out=out, ppo=SMALL, progress=False,
              max_iterations=3, threads=2, **SHORT_GOALS)
    assert r["iteration"] == 2
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["task_config"]["filter"]["use_cbf"] is True and cfg["rsl_rl"]["num_steps_per_env"] == 16
    assert cfg["rsl_rl"]["algorithm"]["desired_kl"] == 0.016
    lines = jsonio.read_jsonl(out / "metrics.jsonl")
    assert [m["iteration"] for m in lines] == [0, 1, 2]
    for key in ("consecutive_successes_ema", "drops_total", "cbf_changed_fraction", "cbf_eps_positive",
                "reward/error", "reward/success", "steps_per_s", "consecutive_successes_ema/cube",
                "consecutive_successes_ema/cone"):
        assert key in lines[-1]
    saved = torch.load(out / "model_1.pt", weights_only=False)["infos"]["success_ema_by_object"]
    assert set(saved) == {"cube", "cuboid", "cylinder", "cone"}  # restored on resume
    # the update on the simulator's 2 threads, logged and checkpointed; rsl_rl's network dump in model.txt
    assert [m["update_threads"] for m in lines] == [2, 2, 2]
    assert torch.load(out / "model_1.pt", weights_only=False)["infos"]["update_threads"] == 2
    assert "Actor Model" in (out / "model.txt").read_text()
    assert (out / "model_1.pt").exists() and not (out / "model_3.pt").exists()
    assert any((out / "tb").iterdir())
    r = train("skill2-reposition", envs=8, steps=64, seed=0, out=out, ppo=SMALL, progress=False, resume=True,
              threads=2, **SHORT_GOALS)
    assert r["iteration"] == 3
    lines = jsonio.read_jsonl(out / "metrics.jsonl")
    assert [m["iteration"] for m in lines] == [0, 1, 2, 3]  # iteration 2 redone from model_1
    assert [m.get("resumed", False) for m in lines] == [False, False, True, False]
    assert lines[2]["resumed_episodes"] == "restored"
    assert (out / "model_3.pt").exists()
    # the checkpoint carried the episodes in progress and the random streams: the resumed run is the
    # uninterrupted one, number for number (episodes ended within these 4 iterations)
    whole = tmp_path / "whole"
    train("skill2-reposition", envs=8, steps=64, seed=0, out=whole, ppo=SMALL, progress=False, threads=2,
          **SHORT_GOALS)
    _assert_same_run(out, whole, "model_3.pt")
    res = evaluate(out, "trained", None, "tuna_can", envs=4, max_steps=5, threads=2)
    obj = res["objects"]["tuna_can"]
    assert res["method"] == "tsigl" and obj["mean_consecutive_successes"] >= 0 and obj["drops"] == 0


def test_eval_command_prints_one_json_document(tiny_run):
    # the CLI's --json output is one JSON document on stdout (rsl_rl's model printout goes to stderr)
    r = CliRunner().invoke(app, ["eval", "--run", str(tiny_run), "--objects", "tuna_can", "--envs", "2",
                                 "--max-steps", "2", "--json"])
    assert r.exit_code == 0, r.stderr
    # strict JSON: 2 control steps end no goal, so the per-goal rate is undefined and printed as null
    printed = jsonio.loads_strict(r.stdout)["objects"]["tuna_can"]
    assert printed["drops"] == 0 and printed["goals_ended"] == 0 and printed["goal_success_rate"] is None


def _first_actions(monkeypatch, run, **kw):
    """The action tensor of the first control step of ``evaluate(run, ...)`` on 4 envs (and the task config
    it ran under, as ``res["_config"]``)."""
    seen = []
    real_step = TsiglVecEnv.step

    def step(self, actions):
        seen.append((actions.clone(), self.task.config))
        return real_step(self, actions)

    monkeypatch.setattr(TsiglVecEnv, "step", step)
    res = evaluate(run, "trained", None, "tuna_can", envs=4, max_steps=1, threads=2, **kw)
    monkeypatch.setattr(TsiglVecEnv, "step", real_step)
    res["_config"] = seen[0][1]
    return res, seen[0][0]


def _stored_friction_mu(run):
    return json.loads((run / "config.json").read_text())["task_config"]["filter"]["friction_mu"]


@pytest.mark.slow
def test_an_interrupted_e2e_run_resumes_into_the_uninterrupted_one(tmp_path):
    # e2e carries its own episode state (the smoothed joint targets, the PD hand's latency lines): a run
    # resumed from its checkpoint goes on number for number, like TSIGL's above
    kw = dict(envs=8, steps=64, seed=0, ppo=SMALL, progress=False, threads=1, method="e2e")
    train("skill3-reorient", out=tmp_path / "run", max_iterations=3, **kw)
    train("skill3-reorient", out=tmp_path / "run", resume=True, **kw)
    train("skill3-reorient", out=tmp_path / "whole", **kw)
    resumed = jsonio.read_jsonl(tmp_path / "run" / "metrics.jsonl")
    assert [m.get("resumed_episodes") for m in resumed] == [None, None, "restored", None]
    _assert_same_run(tmp_path / "run", tmp_path / "whole", "model_3.pt")


def test_evaluate_checkpoint_and_stochastic_actions(tmp_path, monkeypatch, tiny_run):
    out = tiny_run  # 2 iterations, model_0.pt and model_1.pt
    res, newest = _first_actions(monkeypatch, out)
    assert res["checkpoint"].endswith("model_1.pt") and res["stochastic"] is False
    digest_newest = res["policy_sha256"]
    res, older = _first_actions(monkeypatch, out, checkpoint=out / "model_0.pt")
    assert res["checkpoint"].endswith("model_0.pt") and not torch.allclose(newest, older)
    # the result names the policy by its weights: another checkpoint, another digest; the same one copied
    # to a policy-only file (as archived), the same digest
    assert res["policy_sha256"] == policy_digest(out / "model_0.pt") != digest_newest
    write_policy_checkpoint(out / "model_1.pt", tmp_path / "archived" / "model_1.pt")
    assert policy_digest(tmp_path / "archived" / "model_1.pt") == digest_newest
    rng = torch.get_rng_state()
    res, noisy = _first_actions(monkeypatch, out, stochastic=True)
    _, again = _first_actions(monkeypatch, out, stochastic=True)
    assert res["stochastic"] is True and torch.equal(noisy, again)  # seeded
    assert torch.equal(torch.get_rng_state(), rng)  # the caller's RNG is left alone
    # the samples scatter about the mean with the policy's std (1.0 after 2 tiny iterations)
    assert 0.6 < float((noisy - newest).std()) < 1.4
    # deployed under the friction filter: same policy, same first action, the filter's rows switched on
    res, fric = _first_actions(monkeypatch, out, method="tsigl-friction")
    assert res["method"] == "tsigl-friction" and res["trained_method"] == "tsigl" and torch.equal(fric, newest)
    assert res["_config"].filter.friction_mu is not None and _stored_friction_mu(out) is None
    with pytest.raises(ValueError, match="does not act as the run's method 'tsigl'"):
        evaluate(out, "trained", "skill3-reorient", "tuna_can", envs=2, method="e2e")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        evaluate(out, "trained", None, "tuna_can", envs=2, method="nope")
    with pytest.raises(FileNotFoundError, match="no checkpoint file"):
        evaluate(out, "trained", None, "tuna_can", envs=2, checkpoint=out / "model_9.pt")
    with pytest.raises(ValueError, match="apply to policy 'trained' only"):
        evaluate(None, "ftodg", "skill2-reposition", stochastic=True)


def test_evaluate_ftodg_baseline_and_errors():
    res = evaluate(None, "ftodg", "skill2-reposition", "tuna_can", envs=4, max_steps=3, threads=2)
    assert set(res["objects"]) == {"tuna_can"}
    with pytest.raises(ValueError, match="valid policies"):
        evaluate(None, "random", "skill2-reposition")
    with pytest.raises(ValueError, match="run_dir"):
        evaluate(None, "trained", "skill2-reposition")
    with pytest.raises(ValueError, match=r"ftodg_action must lie in \[-1, 1\]"):
        evaluate(None, "ftodg", "skill2-reposition", ftodg_action=2.0)
    with pytest.raises(ValueError, match="ftodg_action applies to policy 'ftodg' only"):
        evaluate(None, "trained", "skill2-reposition", ftodg_action=1.0)


def test_first_resets_counted_once_per_env_and_reported_to_the_bar():
    from tsigl.rl.evaluate import _run_to_first_resets

    class ScriptedEnv:  # dones and successes at reset scripted per step; env 0 resets twice
        num_envs = 3
        dones = [[1, 0, 0], [1, 1, 0], [0, 0, 0], [0, 0, 1], [1, 1, 1]]
        succ = [[7], [2, 9], [], [4], [0, 0, 0]]

        def __init__(self):
            self.t = 0

        def get_observations(self):
            return torch.zeros(3, 1)

        def step(self, a):
            d, s = self.dones[self.t], self.succ[self.t]
            self.t += 1
            return torch.zeros(3, 1), None, torch.tensor(d), {"log": {"/successes_at_reset": torch.tensor(s)}}

    env, told = ScriptedEnv(), []
    first = _run_to_first_resets(env, lambda obs: torch.zeros(3, 1), limit=10, on_reset=told.append)
    assert first.tolist() == [7, 9, 4] and told == [1, 1, 1] and env.t == 4  # stops once all have reset
    env = ScriptedEnv()
    assert _run_to_first_resets(env, lambda obs: torch.zeros(3, 1), limit=2).tolist() == [7, 9, -1]


def test_evaluate_progress_bar_counts_every_env(capsys):
    evaluate(None, "ftodg", "skill2-reposition", ("tuna_can", "spam_can"), envs=2, max_steps=2, threads=2,
             progress=True)
    err = capsys.readouterr().err
    assert "4/4" in err and "eval spam_can" in err  # the capped, unfinished envs complete the bar


def test_episode_stats_goal_success_rate_by_hand():
    from tsigl.rl.vecenv import EpisodeStats

    st = EpisodeStats()
    assert np.isnan(st.goal_success_rate)
    z = np.zeros(4, dtype=bool)

    def info(success=z, timeout=z, drop=z):
        return {"success": success, "timeout": timeout, "drop": drop, "cbf_changed": z, "cbf_eps": np.zeros(4),
                "final_successes": np.zeros(4)}

    st.update(info(success=np.array([1, 1, 0, 1], bool)), z)
    st.update(info(timeout=np.array([0, 1, 0, 0], bool)), np.array([0, 1, 0, 0], bool))
    st.update(info(drop=np.array([0, 0, 1, 0], bool), success=np.array([1, 0, 0, 0], bool)), np.array([0, 0, 1, 0], bool))
    # 4 reached, 1 timed out, 1 dropped
    assert st.goals_reached == 4 and st.goals_timed_out == 1 and st.drops == 1
    assert st.goal_success_rate == pytest.approx(4 / 6) and st.summary()["goal_success_rate"] == pytest.approx(4 / 6)


@pytest.mark.slow
def test_ppo_overrides_parse_validate_and_reach_the_runner(tmp_path):
    from tsigl.rl.train import ppo_overrides

    p = ppo_overrides(["init_std=0.3", "hidden_dims=32,16", "num_mini_batches=2", "schedule=fixed",
                       "obs_normalization=false"])
    assert p.init_std == 0.3 and p.hidden_dims == (32, 16) and p.num_mini_batches == 2
    assert p.schedule == "fixed" and p.obs_normalization is False and p.learning_rate == PPOConfig().learning_rate
    cases = [(["init_std"], "write KEY=VALUE"), (["foo=1"], "unknown PPO setting 'foo'; valid settings: num_steps"),
             (["init_std=x"], "bad value 'x' for PPO setting init_std"), (["init_std=-1"], "init_std must be a finite"),
             (["gamma=1.5"], r"gamma must lie in \(0, 1\]"), (["num_mini_batches=0"], "integer >= 1"),
             (["schedule=cosine"], "schedule must be 'adaptive' or 'fixed'"),
             (["init_std=1", "init_std=2"], "given twice"),
             (["distribution=cauchy"], "distribution must be one of 'gaussian', 'beta', got 'cauchy'"),
             (["distribution=beta", "init_std=0.3"], "init_std applies to distribution 'gaussian' only")]
    for pairs, msg in cases:
        with pytest.raises(ValueError, match=msg):
            ppo_overrides(pairs)
    with pytest.raises(ValueError, match="cannot be overridden here: method .soft3. sets gamma = 0.995"):
        ppo_overrides(["gamma=0.9"], method="soft3")
    # the CLI: one line on stderr, no traceback; a valid override lands in config.json
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "train", "--ppo", "nope=1", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith("error: unknown PPO setting 'nope'")
    out = tmp_path / "run"
    train("skill2-reposition", envs=8, steps=16, seed=0, out=out, progress=False, threads=2,
          ppo=ppo_overrides(["init_std=0.3", "hidden_dims=32,32"]))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["ppo"]["init_std"] == 0.3 and cfg["rsl_rl"]["actor"]["distribution_cfg"]["init_std"] == 0.3
    assert cfg["rsl_rl"]["actor"]["hidden_dims"] == [32, 32]


def test_beta_policy_trains_samples_inside_the_bounds_and_deploys(tmp_path):
    from tsigl.rl.train import ppo_overrides

    out = tmp_path / "beta"
    ppo = ppo_overrides(["distribution=beta", "hidden_dims=32,32", "save_interval=1"])
    train("skill2-reposition", envs=8, steps=32, seed=0, out=out, progress=False, threads=2, ppo=ppo)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["ppo"]["distribution"] == "beta"
    assert cfg["rsl_rl"]["actor"]["distribution_cfg"] == {"class_name": "BetaDistribution", "action_range": [-1.0, 1.0]}
    env = TsiglVecEnv(make_task("skill2-reposition", n_envs=8, seed=0, threads=2))
    runner = make_runner(env, ppo_from_dict(cfg["ppo"]))
    runner.load(str(out / "model_1.pt"))
    actor = runner.alg.get_policy()
    obs = env.get_observations()
    with torch.inference_mode():
        a = torch.cat([actor(obs, stochastic_output=True) for _ in range(200)])
        mean = actor(obs)
    # Beta samples lie strictly inside [-1, 1], with noise left on both sides of the deterministic mean
    assert a.min() > -1 and a.max() < 1 and a.std() > 0.1
    assert (mean.abs() < 1).all() and torch.allclose(actor.output_mean[:8], mean, atol=1e-6)
    # resuming under another distribution is refused; the trained policy deploys deterministically
    with pytest.raises(ValueError, match="PPO settings differ in distribution$"):
        train("skill2-reposition", envs=8, steps=48, seed=0, out=out, resume=True, progress=False, threads=2,
              ppo=ppo_overrides(["hidden_dims=32,32", "save_interval=1"]))
    res = evaluate(out, "trained", None, "tuna_can", envs=2, max_steps=3, threads=2)
    assert res["checkpoint"].endswith("model_1.pt") and set(res["objects"]) == {"tuna_can"}


@pytest.mark.slow
def test_task_settings_from_the_cli_and_resume_refuses_a_changed_task(tmp_path):
    from tsigl.cli.common import task_settings as _task_settings

    assert _task_settings(["goal_pos_range=0.008,0.008,0.004", "k_max=none", "f_min=3"]) == {
        "goal_pos_range": (0.008, 0.008, 0.004), "k_max": None, "f_min": 3.0}
    for pairs, msg in [(["use_cbf=false"], "task setting 'use_cbf' cannot be overridden here: the method sets it"),
                       (["n_envs=4"], "use --envs"), (["seed=1"], "set by train's --seed"),
                       (["nope=1"], "unknown task setting 'nope'"),
                       (["f_min=abc"], "bad value 'abc' for task setting f_min")]:
        with pytest.raises(ValueError, match=msg):
            _task_settings(pairs)
    out = tmp_path / "run"
    small = PPOConfig(hidden_dims=(32, 32), save_interval=1)
    train("skill2-reposition", envs=8, steps=16, seed=0, out=out, ppo=small, progress=False, threads=2,
          goal_pos_range=(0.008, 0.008, 0.004))
    assert json.loads((out / "config.json").read_text())["task_config"]["goals"]["goal_pos_range"] == [0.008, 0.008, 0.004]
    # resuming with today's default goal range would continue another task: refused, naming the field
    with pytest.raises(ValueError, match=r"its task settings differ: goal_pos_range \[0.008, 0.008, 0.004\] -> "
                                         r"\[0.0095, 0.0095, 0.0095\]"):
        train("skill2-reposition", envs=8, steps=32, seed=0, out=out, ppo=small, progress=False, resume=True,
              threads=2)
    r = train("skill2-reposition", envs=8, steps=32, seed=0, out=out, ppo=small, progress=False, resume=True,
              threads=1, goal_pos_range=(0.008, 0.008, 0.004))  # same task; threads may differ
    assert r["iteration"] == 1
    # the CLI: a bad --set is one line on stderr
    res = subprocess.run([sys.executable, "-m", "tsigl.cli", "eval", "--policy", "ftodg", "--task", "skill2-reposition",
                          "--set", "seed=3"], capture_output=True, text=True)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert res.stderr.strip() == ("error: task setting 'seed' cannot be overridden here: set by train's --seed; "
                                  "evaluation uses its own")


def test_task_settings_diff_compares_the_grasp_files():
    from tsigl.rl.train import grasp_files, task_settings_diff
    from tsigl.tasks.grasps import PACKAGED_DIR
    from tsigl.tasks.registry import task_config

    tcfg = task_config("skill2-reposition", n_envs=4, objects=("cube", "cone"))
    files = grasp_files(tcfg)
    stored = json.loads(json.dumps(tcfg.to_dict(), default=list))  # as config.json holds it
    assert set(files) == {"cube", "cone"} and all((PACKAGED_DIR / f).is_file() for f in files.values())
    same = {"task_config": stored, "grasp_files": dict(files)}
    assert task_settings_diff(same, tcfg) == []
    old = {"task_config": stored, "grasp_files": {**files, "cube": "cube-th-ff-mf-0000000000.npz"}}
    assert task_settings_diff(old, tcfg) == [f"grasp file of cube 'cube-th-ff-mf-0000000000.npz' -> {files['cube']!r}"]
    # runs from before grasp files were recorded are compared on their settings alone
    assert task_settings_diff({"task_config": stored}, tcfg) == []
    # skill 3's four-finger grasps are other files
    four = grasp_files(task_config("skill3-reorient", n_envs=4, objects=("cube",)))
    assert four["cube"] != files["cube"] and four["cube"].startswith("cube-th-ff-mf-rf-")


def test_a_run_from_before_a_field_existed_is_compared_with_the_value_it_simulated():
    import dataclasses

    from tsigl.rl.train import task_settings_diff
    from tsigl.tasks.registry import task_config

    tcfg = task_config("skill2-reposition", n_envs=4)
    stored = json.loads(json.dumps(tcfg.flat_dict(), default=list))  # flat, as those runs recorded it
    del stored["noslip_iterations"]  # as in every run shipped before the field: the hand model's 10
    assert task_settings_diff({"task_config": stored}, dataclasses.replace(tcfg, noslip_iterations=10)) == []
    assert task_settings_diff({"task_config": stored}, dataclasses.replace(tcfg, noslip_iterations=0)) == [
        "noslip_iterations 10 -> 0"]


def test_episode_stats_keep_one_success_ema_per_object():
    from tsigl.rl.vecenv import EpisodeStats

    st = EpisodeStats(groups=np.array(["a", "a", "b"]))
    z = np.zeros(3, dtype=bool)

    def step(done, successes):
        st.update({"success": z, "timeout": z, "drop": z, "cbf_changed": z, "cbf_eps": np.zeros(3),
                   "final_successes": np.array(successes, float)}, np.array(done, bool))

    step([1, 0, 1], [10, 0, 40])  # a: 0.1 * 10, b: 0.1 * 40, all: 0.1 * mean(10, 40)
    step([0, 1, 0], [0, 30, 0])   # only a moves
    assert st.group_ema["a"] == pytest.approx(0.9 * 1.0 + 3.0)
    assert st.group_ema["b"] == pytest.approx(4.0)
    assert st.success_ema == pytest.approx(0.9 * 2.5 + 3.0)
    assert st.summary()["consecutive_successes_ema/b"] == pytest.approx(4.0)
    assert not any(k.startswith("consecutive_successes_ema/") for k in EpisodeStats().summary())


def test_episode_stats_split_goal_outcomes_by_goal_size():
    from tsigl.rl.vecenv import EpisodeStats

    st = EpisodeStats()
    f, t = False, True
    # 5 envs; sizes 0.1 (bin 0), 0.3 (bin 1), 0.3, 0.9 (bin 3), 1.0 (bin 3: the top edge)
    size = np.array([0.1, 0.3, 0.3, 0.9, 1.0])
    base = {"cbf_changed": np.zeros(5, bool), "cbf_eps": np.zeros(5), "final_successes": np.zeros(5)}
    st.update(base | {"success": np.array([t, t, f, f, t]), "timeout": np.array([f, f, t, t, f]),
                      "drop": np.array([f, f, f, f, f]), "goal_size": size}, np.zeros(5, bool))
    st.update(base | {"success": np.array([f, f, f, f, f]), "timeout": np.array([f, f, f, f, f]),
                      "drop": np.array([f, t, f, t, f]), "goal_size": size}, np.zeros(5, bool))
    bins = st.goal_success_by_size
    assert [b["size"] for b in bins] == [[0.0, 0.25], [0.25, 0.5], [0.5, 0.75], [0.75, 1.0]]
    assert [b["goals"] for b in bins] == [1, 3, 0, 3]
    assert [b["rate"] for b in bins] == [1.0, pytest.approx(1 / 3), None, pytest.approx(1 / 3)]
    assert sum(b["goals"] for b in bins) == st.goals_ended


def test_resume_from_a_checkpoint_without_a_fitting_env_state_restarts_the_episodes_and_says_why(capsys):
    from pathlib import Path

    from tsigl.rl.snapshot import env_state
    from tsigl.rl.train import _restore_rollout_state

    env = TsiglVecEnv(make_task("skill2-reposition", n_envs=4, threads=2, seed=0))
    old = {"success_ema": 3.5, "drops_total": 7, "success_ema_by_object": {"cube": 2.0, "nope": 9.0}}
    assert _restore_rollout_state(env, old, Path("model_49.pt")) == "restarted"
    assert (env.stats.success_ema, env.stats.drops_total, env.stats.group_ema["cube"]) == (3.5, 7, 2.0)
    assert "nope" not in env.stats.group_ema
    assert "model_49.pt: every episode restarts, since it predates saving" in capsys.readouterr().err
    # another task's state (a shorter hold), and this task's from code that has lost a piece of state
    other = TsiglVecEnv(make_task("skill2-reposition", n_envs=4, threads=2, seed=0, hold_time=1.0))
    misfit = {**old, "env_state": env_state(other), "torch_rng": torch.get_rng_state(), "numpy_rng": None}
    assert _restore_rollout_state(env, misfit, Path("model_99.pt")) == "restarted"
    assert "(TsiglVecEnv.task.config: the snapshot's TaskConfig differs" in capsys.readouterr().err
    twin = TsiglVecEnv(make_task("skill2-reposition", n_envs=4, threads=1, seed=0))  # threads: speed only
    twin.step(torch.ones(4, 9))
    misfit["env_state"] = env_state(twin)
    del misfit["env_state"]["task"][1]["x_d"]
    assert _restore_rollout_state(env, misfit, Path("model_99.pt")) == "restarted"
    assert "its env state does not fit this code (TsiglVecEnv.task.x_d is not in" in capsys.readouterr().err
    assert env.task.episode_length.max() == 0  # nothing was written
    rng = torch.get_rng_state()
    torch.rand(3)
    good = {**old, "env_state": env_state(twin), "torch_rng": rng, "numpy_rng": np.random.get_state()}
    assert _restore_rollout_state(env, good, Path("model_149.pt")) == "restored"
    assert torch.equal(torch.get_rng_state(), rng) and (env.task.episode_length == 1).all()
    for e in (env, other, twin):
        e.close()


def test_a_sigterm_checkpoints_the_current_iteration_and_the_resume_goes_on_from_it(tmp_path, monkeypatch):
    import os
    import signal

    import tsigl.rl.train as T

    out = tmp_path / "run"
    real = T.collect_rollout
    calls = []

    def collect(alg, env, obs, steps):  # the signal arrives in the middle of the third rollout
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return real(alg, env, obs, steps)

    monkeypatch.setattr(T, "collect_rollout", collect)
    ppo = PPOConfig(hidden_dims=(32, 32), save_interval=50)
    with pytest.raises(T.TrainingInterrupted, match=r"SIGTERM: stopped .* after iteration 3/5, checkpointed as model_2"):
        train("skill2-reposition", envs=8, steps=80, seed=0, out=out, ppo=ppo, progress=False, threads=2)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is gone again
    assert [p.name for p in sorted(out.glob("model_*.pt"))] == ["model_2.pt"]  # the iteration the signal hit
    monkeypatch.setattr(T, "collect_rollout", real)
    r = train("skill2-reposition", envs=8, steps=80, seed=0, out=out, ppo=ppo, progress=False, threads=2,
              resume=True)
    lines = jsonio.read_jsonl(out / "metrics.jsonl")
    assert r["iteration"] == 4 and [m["iteration"] for m in lines] == [0, 1, 2, 3, 4]
    assert lines[3]["resumed_episodes"] == "restored"


@pytest.mark.slow
def test_the_train_command_stops_on_sigterm_with_a_checkpoint_and_exit_code_130(tmp_path):
    import os
    import signal
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tsigl.cli", "train", "--envs", "4", "--steps", "100000", "--out", str(out),
           "--ppo", "hidden_dims=16", "--set", "threads=1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    metrics = out / "metrics.jsonl"
    deadline = time.time() + 300
    while not (metrics.exists() and metrics.read_text().strip()) and p.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted: SIGTERM: stopped" in err and "Traceback" not in err
    done = len(metrics.read_text().splitlines())
    assert [c.name for c in out.glob("model_*.pt")] == [f"model_{done - 1}.pt"]


def test_ppo_losses_keep_the_5x_convention_for_either_rsl_rl_major_version():
    from tsigl.rl.train import _ppo_losses

    # 5.x: the losses alone, entropy as the mean entropy
    assert _ppo_losses({"value": 2.0, "surrogate": -0.1, "entropy": 12.5}) == {
        "value": 2.0, "surrogate": -0.1, "entropy": 12.5}
    # 6.x: (losses, stats), entropy as the loss -entropy
    six = ({"value": 2.0, "surrogate": -0.1, "entropy": -12.5}, {"Optimizer/learning_rate": 1e-3})
    assert _ppo_losses(six) == {"value": 2.0, "surrogate": -0.1, "entropy": 12.5}
