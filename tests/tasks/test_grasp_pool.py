"""The grasp pool: resolved before a task is built (``grasp_pool``, in ``make_task``) and handed to it.

The pool used to be looked up by the task itself while it built its simulator, which made tasks/ import
the grasp screen, which builds a task. The values pinned here were taken from that code, before the pool
moved out of the task: the same grasps must reach the same envs in the same order, bit for bit.
"""

import hashlib

import numpy as np
import pytest

from tsigl.tasks.base import Task
from tsigl.tasks.e2e import E2ETask
from tsigl.tasks.episode import check_grasp_pool
from tsigl.tasks.grasp_screen import grasp_pool, task_grasps
from tsigl.tasks.grasps import GraspSet, load_or_make_grasps
from tsigl.tasks.registry import make_task, task_config


def _sha(a: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


#: case -> (task, method, settings, per env (object, index in the object's cached grasps), sha1 of the
#: envs' grasp qpos, of their spring rest postures, of their drop reach), as the code before the change gave
#: them (grasp version 1, the grasps of that time). The screened case (tsigl-safe) starts from the cube's grasps
#: but 4 and from the bottle's grasp 2 only.
BEFORE = {
    "skill2-cube": ("skill2-reposition", None, dict(n_envs=4, objects=("cube",), seed=0, grasp_version=1),
                    [("cube", 2), ("cube", 4), ("cube", 3), ("cube", 6)],
                    "bbe1c48b9099d4db", "c660b7f081591dad", "5a11db708c5e7e7b"),
    "skill2-safe-cube-bottle": ("skill2-reposition", "tsigl-safe",
                                dict(n_envs=4, objects=("cube", "mustard_bottle"), seed=3, grasp_version=1),
                                [("cube", 7), ("mustard_bottle", 2), ("cube", 2), ("mustard_bottle", 2)],
                                "489e27dd26aa187b", "deaac8f439d46650", "338c4839191feb8a"),
    "skill3-e2e-cube": ("skill3-reorient", "e2e", dict(n_envs=4, objects=("cube",), seed=1, grasp_version=1),
                        [("cube", 5), ("cube", 0), ("cube", 1), ("cube", 4)],
                        "120ab5385e78af7c", "9c8057b4f680d52f", "8973c96819ffbde9"),
}


@pytest.mark.parametrize("case", list(BEFORE))
def test_a_task_starts_from_the_grasps_it_started_from_before_the_pool_moved_out(case):
    name, method, kw, envs, qpos_sha, spring_sha, reach_sha = BEFORE[case]
    cfg = task_config(name, method=method, threads=1, **kw)
    t = make_task(name, config=cfg)
    try:
        t.reset()
        full = {o: load_or_make_grasps(o, cfg.fingers, version=cfg.grasp_version) for o in cfg.object_names}
        got = [(str(o), int(np.flatnonzero((full[str(o)].qpos == q).all(1))[0]))
               for o, q in zip(t.env_object, t.grasp_qpos)]
        assert got == envs
        assert (_sha(t.grasp_qpos), _sha(t.grasp_hand_q), _sha(t.obj_reach)) == (qpos_sha, spring_sha, reach_sha)
        np.testing.assert_array_equal(t.sim.qpos, t.grasp_qpos)  # the initial state is the grasp itself
    finally:
        t.close()


def test_the_pool_is_each_objects_task_grasps_in_the_configs_order():
    # grasp version 1, whose screen leaves out some of the bottle's grasps (version 2's keeps them all)
    cfg = task_config("skill2-reposition", method="tsigl-safe", n_envs=4, objects=("mustard_bottle", "cube"),
                      grasp_version=1)
    pool = grasp_pool(cfg)
    assert list(pool) == ["mustard_bottle", "cube"] == list(cfg.object_names)
    for obj, gs in pool.items():
        want = task_grasps(obj, cfg)
        np.testing.assert_array_equal(gs.qpos, want.qpos)
        np.testing.assert_array_equal(gs.spring_ref, want.spring_ref)
    # screened where the config asks for the screen: fewer of the bottle's grasps than it has cached
    assert len(pool["mustard_bottle"]) < len(load_or_make_grasps("mustard_bottle", version=1))


def test_a_task_built_from_a_pool_is_the_task_make_task_builds():
    cfg = task_config("skill2-reposition", n_envs=4, threads=1, objects=("cube", "cylinder"), seed=2)
    a, b = make_task("skill2-reposition", config=cfg), Task(cfg, grasps=grasp_pool(cfg))
    try:
        for attr in ("env_object", "grasp_qpos", "grasp_hand_q", "obj_reach"):
            np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
        np.testing.assert_array_equal(a.reset(), b.reset())
    finally:
        a.close()
        b.close()


def test_the_task_uses_the_pool_it_is_given():
    cfg = task_config("skill2-reposition", n_envs=3, threads=1, objects=("cube",))
    gs = load_or_make_grasps("cube")
    one = GraspSet("cube", gs.fingers, gs.qpos[[4]], [gs.objects[4]], gs.spring_ref[[4]])
    t = Task(cfg, grasps={"cube": one})
    try:
        np.testing.assert_array_equal(t.grasp_qpos, np.repeat(gs.qpos[[4]], 3, axis=0))
    finally:
        t.close()


def test_a_pool_that_does_not_fit_the_task_is_a_one_line_error():
    cfg = task_config("skill2-reposition", n_envs=2, objects=("cube",))
    cube = load_or_make_grasps("cube")
    cases = [
        (None, "needs its grasp pool"),
        ({}, "missing cube"),
        ({"cube": cube, "cylinder": cube}, "not the task's cylinder"),
        ({"cube": "grasps"}, "must be a GraspSet"),
        ({"cube": load_or_make_grasps("cube", ("th", "ff", "mf", "rf"))}, "for fingers"),
        ({"cube": load_or_make_grasps("cylinder")}, "of 'cube'"),
    ]
    for grasps, match in cases:
        with pytest.raises(ValueError, match=match) as e:
            check_grasp_pool(grasps, cfg)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="needs its grasp pool"):
        Task(cfg)
    e2e = task_config("skill3-reorient", method="e2e", n_envs=2, objects=("cube",))
    with pytest.raises(ValueError, match="needs its grasp pool"):
        E2ETask(e2e)
    with pytest.raises(ValueError, match="must be a TaskConfig"):
        grasp_pool({"objects": ("cube",)})
