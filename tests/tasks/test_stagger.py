"""``stagger_starts``: first episodes cut after a random number of successes, so the envs stop ending in
step; cut episodes are truncated, are no time-outs, stay out of the success EMA, and change no other stream."""

import numpy as np
import pytest

from tsigl.rl.vecenv import EpisodeStats
from tsigl.tasks.registry import make_task

N, CAP = 8, 5


def _run(stagger: bool, steps: int = 12):
    # every goal is within δ at once and one control step of holding reaches it: one success per step
    task = make_task("skill2-reposition", n_envs=N, threads=1, objects=("cube",), randomize=False, delta=1.0,
                     hold_time=0.05, max_successes=CAP, stagger_starts=stagger, seed=4)
    first_obs = task.reset()
    stats = EpisodeStats()
    rows = []
    for _ in range(steps):
        r = task.step(np.zeros((N, task.num_actions)))
        stats.update(r.info, r.terminated | r.truncated)
        rows.append(r)
    task.close()
    return first_obs, rows, stats


def _first_end(rows):
    done = np.array([r.terminated | r.truncated for r in rows])
    return done.argmax(0) + 1  # the step at which each env's first episode ended


def test_without_stagger_every_env_ends_its_episode_in_step():
    _, rows, stats = _run(False)
    assert (_first_end(rows) == CAP).all()
    assert rows[CAP - 1].terminated.all() and not rows[CAP - 1].info["cut"].any()
    assert stats.episodes == 2 * N and stats.success_ema > 0


def test_staggered_first_episodes_end_at_random_caps_then_run_full():
    obs_plain, plain, _ = _run(False)
    obs, rows, stats = _run(True)
    ends = _first_end(rows)
    assert ends.min() >= 1 and ends.max() <= CAP and len(set(ends.tolist())) > 1  # spread, not in step
    for i, k in enumerate(ends):
        r = rows[k - 1]
        if k < CAP:  # cut: truncated (bootstrapped), not terminated, no time-out, not counted
            assert r.truncated[i] and not r.terminated[i] and r.info["cut"][i] and not r.info["timeout"][i]
            assert r.info["final_successes"][i] == k
        else:  # a cap of max_successes is the ordinary end
            assert r.terminated[i] and not r.info["cut"][i]
        # the next episode runs to max_successes (only first episodes are cut)
        later = np.array([rr.terminated[i] | rr.truncated[i] for rr in rows[k:]])
        assert later.argmax() + 1 == CAP and not any(rr.info["cut"][i] for rr in rows[k:])
    cut = sum(int(r.info["cut"].sum()) for r in rows)
    assert cut == int((ends < CAP).sum()) > 0
    # cut episodes stay out of the episode count and the EMA: the counted ones all reached CAP here
    assert stats.episodes == sum(int(((r.terminated | r.truncated) & ~r.info["cut"]).sum()) for r in rows)
    assert stats.successes_at_reset == [float(CAP)] * stats.episodes
    # the goals, physics and noise streams are those of the unstaggered run
    np.testing.assert_array_equal(obs, obs_plain)
    going = ends > 1  # envs cut at the first step start a new episode there
    assert going.any()
    np.testing.assert_array_equal(rows[0].obs[going], plain[0].obs[going])
    np.testing.assert_array_equal(rows[0].reward, plain[0].reward)


def test_an_evaluation_refuses_stagger():
    from tsigl.rl.evaluate import evaluate

    with pytest.raises(ValueError, match="stagger_starts cuts first episodes short"):
        evaluate(None, policy="ftodg", task="skill2-reposition", objects=("cube",), envs=2, stagger_starts=True)


def test_a_snapshot_saved_before_the_stagger_existed_still_restores():
    from tsigl.rl.snapshot import env_state, load_env_state

    task = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1)
    task.reset()
    task.step(np.zeros((2, task.num_actions)))
    old = env_state(task)
    for k in ("episode_cap", "_cut"):  # as a checkpoint of the code before stagger_starts holds it
        del old[k]
    fresh = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1)
    fresh.reset()  # as the training env is built
    load_env_state(fresh, old)
    np.testing.assert_array_equal(fresh.episode_cap, [50, 50])  # as built: no stagger, as those runs had
    np.testing.assert_array_equal(fresh.tracker.successes, task.tracker.successes)
    old["bogus"] = ("value", 1)
    with pytest.raises(ValueError, match="bogus"):
        load_env_state(fresh, old)
    task.close(), fresh.close()
