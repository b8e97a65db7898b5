"""Env snapshots (tsigl.rl.snapshot): a restored env steps exactly as the original; misfits are refused
before anything is written."""

import threading

import numpy as np
import pytest
import torch

from tsigl.rl.snapshot import env_state, load_env_state
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task


def _env(task="skill2-reposition", method="tsigl", n=6, seed=3):
    # short goals, so that episodes end and reset within the steps below
    return TsiglVecEnv(make_task(task, method=method, n_envs=n, threads=2, seed=seed, goal_time=0.3, hold_time=0.1))


def _actions(env, steps, seed=0):
    rng = np.random.default_rng(seed)
    return [torch.as_tensor(rng.uniform(-1, 1, (env.num_envs, env.num_actions)), dtype=torch.float32)
            for _ in range(steps)]


@pytest.mark.slow
@pytest.mark.parametrize("task,method", [("skill2-reposition", "tsigl"), ("skill3-reorient", "e2e")])
def test_a_restored_env_steps_exactly_as_the_original(task, method):
    a = _env(task, method)
    acts = _actions(a, 50)
    for x in acts[:25]:
        a.step(x)
    state = env_state(a)
    ours = [a.step(x) for x in acts[25:]]
    b = _env(task, method)
    load_env_state(b, state)
    theirs = [b.step(x) for x in acts[25:]]
    fresh = _env(task, method)  # the same env not restored: what a test without the snapshot would see
    other = [fresh.step(x) for x in acts[25:]]
    assert sum(int(o[2].sum()) for o in ours) > 0  # episodes ended (and reset) in the compared steps
    for o, t in zip(ours, theirs):
        assert torch.equal(o[0]["policy"], t[0]["policy"]) and torch.equal(o[1], t[1]) and torch.equal(o[2], t[2])
    assert not all(torch.equal(o[0]["policy"], f[0]["policy"]) for o, f in zip(ours, other))
    assert a.stats.success_ema == b.stats.success_ema and a.stats.drops_total == b.stats.drops_total
    # the randomized physics came back with the state
    pa, pb = a.task.sim.physics_params(), b.task.sim.physics_params()
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)
    for e in (a, b, fresh):
        e.close()


#: The task attributes in an e2e env snapshot saved while E2ETask derived from Task (commit 204bb3d, as
#: env_state wrote them): Task's gain and FTODG state came along, unused, with the joint PD saved as ``pd``.
E2E_TASK_STATE_WHILE_IT_DERIVED_FROM_TASK = (
    "F", "K", "R_d", "_ended_goal_size", "_hi", "_jhi", "_jlo", "_jmask", "_k_rl", "_lat_rng", "_lo", "_obs",
    "_substep_eps", "a_filt", "act_line", "anchor_pos", "anchor_rot", "autoreset", "cbf", "config", "controller",
    "drops_total", "e2e", "env_object", "episode_length", "err", "err_prev", "fingers", "goal_size",
    "grasp_hand_q", "grasp_qpos", "last_action", "n", "num_actions", "obj_reach", "obs_dim", "obs_line", "pd",
    "rng", "sim", "tracker", "x_d", "x_ref")


@pytest.mark.slow
def test_an_e2e_snapshot_saved_while_e2e_derived_from_task_still_resumes_exactly():
    # checkpoints of e2e runs from before E2ETask stopped deriving from Task hold the Task state it carried;
    # the restore skips those names (E2ETask.SNAPSHOT_RETIRED) and goes on bit for bit
    a = _env("skill3-reorient", "e2e")
    acts = _actions(a, 50)
    for x in acts[:25]:
        a.step(x)
    state = env_state(a)
    task = state["task"][1]
    n, g = a.task.n, (4, 1)
    task.update({  # each as the old code wrote it: its kind, and a value of the old shape (nothing read it)
        "K": ("array", np.zeros((n, *g))), "_k_rl": ("array", np.zeros((n, *g))), "a_filt": ("array", -np.ones((n, 22))),
        "_jmask": ("array", np.ones((4, 5), bool)), "_jlo": ("array", np.zeros(16)), "_jhi": ("array", np.ones(16)),
        "_substep_eps": ("array", np.zeros(n)), "err": ("array", np.zeros((n, 3))), "err_prev": ("array", np.zeros((n, 3))),
        "x_ref": ("array", np.zeros((n, 3))), "cbf": ("value", None), "controller": ("skip", None)})
    for k in type(a.task).SNAPSHOT_ADDED:  # newer than those checkpoints (the stagger's state)
        del task[k]
    assert sorted(task) == sorted(E2E_TASK_STATE_WHILE_IT_DERIVED_FROM_TASK)
    ours = [a.step(x) for x in acts[25:]]
    b = _env("skill3-reorient", "e2e")
    load_env_state(b, state)
    theirs = [b.step(x) for x in acts[25:]]
    assert sum(int(o[2].sum()) for o in ours) > 0
    for o, t in zip(ours, theirs):
        assert torch.equal(o[0]["policy"], t[0]["policy"]) and torch.equal(o[1], t[1]) and torch.equal(o[2], t[2])
    assert b.task.controller is b.task.pd and b.task.cbf is None  # what other code reads, not state
    # only the retired names are skipped: other state the code does not know is still refused
    task["gone"] = ("value", 1)
    with pytest.raises(ValueError, match="holds gone, which this env does not"):
        load_env_state(b, state)
    for e in (a, b):
        e.close()


def test_a_snapshot_that_does_not_fit_is_refused_and_writes_nothing():
    a, small = _env(n=6), _env(n=4, seed=5)
    for x in _actions(a, 5):
        a.step(x)
    before = env_state(small)
    with pytest.raises(ValueError, match=r"task\.config: the snapshot.s TaskConfig differs"):
        load_env_state(small, env_state(a))
    after = env_state(small)
    assert np.array_equal(before["_obs"][1]["policy"], after["_obs"][1]["policy"])
    assert np.array_equal(before["task"][1]["x_d"][1], after["task"][1]["x_d"][1])
    # code that gained or lost a piece of state since the snapshot
    state = env_state(a)
    del state["task"][1]["x_d"]
    with pytest.raises(ValueError, match=r"TsiglVecEnv\.task\.x_d is not in the snapshot"):
        load_env_state(a, state)
    state = env_state(a)
    state["task"][1]["gone"] = ("value", 1)
    with pytest.raises(ValueError, match="holds gone, which this env does not"):
        load_env_state(a, state)
    with pytest.raises(ValueError, match="an env state is a dict"):
        load_env_state(a, [1, 2])
    a.close()
    small.close()


def test_state_of_an_unknown_kind_is_an_error_not_dropped():
    env = _env(n=2)
    env.task.lock = threading.Lock()
    with pytest.raises(TypeError, match=r"cannot snapshot TsiglVecEnv\.task\.lock"):
        env_state(env)
    with pytest.raises(TypeError, match="needs an env of tsigl's"):
        env_state(object())
    env.close()
