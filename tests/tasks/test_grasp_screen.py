"""The grasp screen: which cached grasps K_max through the paper's filter drops, and a task that keeps only
the others."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from tsigl.rl.train import grasp_files
from tsigl.tasks.grasp_screen import ScreenConfig, run_screen, screen_config, screen_file, screened_grasps
from tsigl.tasks.grasps import cache_dir, load_or_make_grasps
from tsigl.tasks.registry import make_task, task_config

os.environ.setdefault("MUJOCO_GL", "egl")
BOTTLE = "mustard_bottle"
SMALL = ScreenConfig(envs_per_grasp=4, steps=150)


def _write_screen(obj: str, kept: list[int], drops: list[int], fingers=("th", "ff", "mf")) -> None:
    """A screen result in the cache (it is read before the package's), as if the screen had run."""
    path = cache_dir() / screen_file(obj, fingers)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"object": obj, "drops": drops, "kept": kept}))


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TSIGL_CACHE", str(tmp_path))
    # the grasps themselves come from the package (same key), only the screens are written here
    return tmp_path


def test_the_screen_rejects_the_bottle_grasp_that_drops():
    # the shipped screen (16 envs x 600 steps per grasp) dropped the bottle 1, 7, 0 and 106 times on its four
    # grasps; at 4 envs x 150 steps the screen still finds grasp 3 (a drop every ~90 env-steps) and keeps
    # grasp 2 (none in 9,600); grasps 0 and 1 drop too rarely for a screen this small to be sure of them
    r = run_screen(BOTTLE, cfg=SMALL, progress=False, version=1)  # grasp version 1's bottle, paper's filter
    assert len(r["drops"]) == len(load_or_make_grasps(BOTTLE, version=1)) == 4
    assert r["drops"][3] > 0 and r["drops"][2] == 0 and 3 not in r["kept"] and 2 in r["kept"]
    assert r["kept"] == [i for i, d in enumerate(r["drops"]) if d == 0]
    # every env reached goals: K_max moves the object, the screen is no idle hold
    assert min(r["goals_reached"]) >= 8
    assert all(e >= g + d for e, g, d in zip(r["goals_ended"], r["goals_reached"], r["drops"]))


def test_a_screen_name_hashes_its_settings():
    assert screen_file(BOTTLE) == screen_file(BOTTLE, cfg=screen_config())
    assert screen_file(BOTTLE, version=1) == screen_file(BOTTLE, cfg=ScreenConfig(), version=1)
    assert screen_file(BOTTLE, version=1) != screen_file(BOTTLE)
    assert screen_file(BOTTLE) != screen_file(BOTTLE, cfg=SMALL)
    assert screen_file(BOTTLE) != screen_file("spam_can")
    assert screen_file(BOTTLE) != screen_file(BOTTLE, ("th", "ff", "mf", "rf"))
    assert screen_file(BOTTLE).startswith("screen-" + load_or_make_grasps(BOTTLE).object_name)


def test_a_screened_task_starts_only_from_kept_grasps(tmp_cache):
    gs = load_or_make_grasps(BOTTLE)
    _write_screen(BOTTLE, kept=[1, 2], drops=[4, 0, 0] + [9] * (len(gs) - 3))
    sub = screened_grasps(BOTTLE)
    assert np.array_equal(sub.qpos, gs.qpos[[1, 2]]) and np.array_equal(sub.spring_ref, gs.spring_ref[[1, 2]])
    cfg = task_config("skill2-reposition", method="tsigl-safe", n_envs=8, objects=(BOTTLE,), threads=1)
    assert cfg.grasp_screen
    t = make_task("skill2-reposition", config=cfg)
    try:
        used = {int(np.flatnonzero((gs.qpos == q).all(1))[0]) for q in t.grasp_qpos}
    finally:
        t.close()
    assert used == {1, 2}
    # the paper's method keeps its pool of every grasp
    t = make_task("skill2-reposition", config=task_config("skill2-reposition", method="tsigl", n_envs=8,
                                                          objects=(BOTTLE,), threads=1))
    try:
        assert {int(np.flatnonzero((gs.qpos == q).all(1))[0]) for q in t.grasp_qpos} == set(range(len(gs)))
    finally:
        t.close()


def test_no_grasp_passing_is_an_error(tmp_cache, tmp_path, monkeypatch):
    n = len(load_or_make_grasps(BOTTLE))
    _write_screen(BOTTLE, kept=[], drops=list(range(1, n + 1)))
    with pytest.raises(RuntimeError, match=f"every one of its {n} grasps"):
        screened_grasps(BOTTLE)
    # a user's object: a one-line ValueError
    from tsigl.objects import get_object

    f = tmp_path / "box.json"
    f.write_text(json.dumps({"name": "small_box", "kind": "box", "size": [0.017, 0.014, 0.012], "mass": 0.04,
                             "friction": 1.0}))
    obj = str(f.resolve())
    import tsigl.tasks.grasp_screen as gscreen

    # the message is what is tested, not the box's grasps: stand the bottle's in for them
    monkeypatch.setattr(gscreen, "load_or_make_grasps",
                        lambda name, fingers, **kw: load_or_make_grasps(BOTTLE, fingers, **kw))
    _write_screen(obj, kept=[], drops=[1, 1, 1, 1])
    with pytest.raises(ValueError, match="'small_box'.*dropped it under the grasp screen") as e:
        screened_grasps(obj)
    assert "\n" not in str(e.value) and get_object(obj).name == "small_box"


def test_each_task_revision_starts_from_its_own_screen():
    four = ("th", "ff", "mf", "rf")
    r1 = task_config("skill3-reorient", method="tsigl-safe", objects=(BOTTLE,), goal_rot_max=0.22, k_max=None,
                     task_revision=1)
    r2 = task_config("skill3-reorient", method="tsigl-safe", objects=(BOTTLE,))
    assert grasp_files(r1) == {BOTTLE: screen_file(BOTTLE, four, revision=1)}
    assert grasp_files(r2) == {BOTTLE: screen_file(BOTTLE, four, revision=2)} == {BOTTLE: screen_file(BOTTLE, four)}
    assert screen_file(BOTTLE, four, revision=1) != screen_file(BOTTLE, four, revision=2)
    # the simplified skill 3 is revision 1; grasp version 1 and the three fingers have one screen each
    easy = task_config("skill3-reorient-easy", method="tsigl-safe", objects=(BOTTLE,))
    assert grasp_files(easy) == grasp_files(r1)
    assert screen_file(BOTTLE, four, version=1, revision=2) == screen_file(BOTTLE, four, version=1)
    with pytest.raises(ValueError, match="no task revision 2"):
        screen_file(BOTTLE, revision=2)


def test_a_run_records_the_screen_it_started_from():
    safe = task_config("skill2-reposition", method="tsigl-safe", objects=(BOTTLE,))
    paper = task_config("skill2-reposition", method="tsigl", objects=(BOTTLE,))
    assert grasp_files(safe) == {BOTTLE: screen_file(BOTTLE)}
    assert grasp_files(paper)[BOTTLE].endswith(".npz")
    # the screen's file names the grasp file it chose among
    assert grasp_files(paper)[BOTTLE].removesuffix(".npz") in grasp_files(safe)[BOTTLE]


@pytest.mark.parametrize("bad, match", [
    ({"envs_per_grasp": 0}, "envs_per_grasp"), ({"steps": 2.5}, "steps"), ({"action": 1.5}, "action"),
])
def test_bad_screen_settings(bad, match):
    with pytest.raises(ValueError, match=match):
        ScreenConfig(**bad)


def test_grasp_screen_must_be_a_bool():
    with pytest.raises(ValueError, match="grasp_screen must be true or false"):
        task_config("skill2-reposition", grasp_screen="yes")


def test_any_method_may_take_or_leave_the_screened_grasps_from_the_cli(tsigl_cli):
    base = ["stress", "--task", "skill2-reposition", "--policy", "kmax", "--objects", BOTTLE, "--envs", "2",
            "--steps", "3", "--threads", "1", "--no-forensics", "--no-progress", "--json"]
    code, out, err = tsigl_cli(*base, "--method", "tsigl", "--set", "grasp_screen=true")
    assert code == 0, err
    assert json.loads(out)["task_overrides"] == {"grasp_screen": True}
    code, out, err = tsigl_cli(*base, "--method", "tsigl-safe", "--set", "grasp_screen=false")
    assert code == 0, err
    # the method's other fields stay its own
    code, _, err = tsigl_cli(*base, "--method", "tsigl", "--set", "goal_ramp_speed=0.04")
    assert code == 2 and "task setting 'goal_ramp_speed' cannot be overridden here: the method sets it" in err


def test_every_catalog_object_has_its_screen_in_the_package():
    """A change to the screen's task renames every screen; without the package's, each first use would screen
    again for minutes (``python -m tsigl.tasks.grasp_screen refresh`` writes them)."""
    from tsigl.objects import ALL_OBJECTS
    from tsigl.tasks.grasp_screen import preset_revisions
    from tsigl.tasks.grasps import FINGER_SETS, LAYOUTS, PACKAGED_DIR

    every = [(o, f, v, r) for v in LAYOUTS for f in FINGER_SETS for r in preset_revisions(f, v) for o in ALL_OBJECTS]
    assert sum(r == 2 for *_, r in every) == len(ALL_OBJECTS)  # skill 3's revision 2 on version 2, of its own
    missing = [screen_file(o, f, version=v, revision=r) for o, f, v, r in every
               if not (PACKAGED_DIR / screen_file(o, f, version=v, revision=r)).is_file()]
    assert not missing, f"run `python -m tsigl.tasks.grasp_screen refresh VERSION`: missing {missing}"
    # and each names the grasp file it screened, with a verdict per grasp
    for o, f, v, rev in every:
        r = json.loads((PACKAGED_DIR / screen_file(o, f, version=v, revision=rev)).read_text())
        assert r["grasp_file"] == grasp_files(task_config(
            "skill2-reposition" if len(f) == 3 else "skill3-reorient", objects=(o,), grasp_version=v))[o]
        assert len(r["drops"]) == len(load_or_make_grasps(o, f, version=v)) and r["kept"]
