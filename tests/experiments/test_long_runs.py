"""Commands that loop over objects (stress, eval, best-fixed) never throw away finished work.

Every object is checked (file, grasps, screen) before the first step, and all that fail are named at once;
each object's result is kept in the results folder as it finishes, so a Ctrl-C or an error partway leaves
them on disk, ``--json`` still prints them with the failed ones under ``errors``, and ``--resume`` skips
them, refusing a folder made under other settings. Where the test is about the bookkeeping, the per-object
simulation is a cheap fake; the impossible object and one resume go through the real command.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tsigl.experiments import stress as stress_mod
from tsigl.rl import evaluate as evaluate_mod
from tsigl.runfolder import FINISHED_FILE, Interrupted, ResultsFolder, settings_diff

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "objects"
TINY = ["--envs", "2", "--threads", "1", "--no-progress", "--json"]
COMMANDS = {  # command -> its arguments over three catalog objects (two for best-fixed's two levels)
    "stress": ["stress", "--objects", "cube,tuna_can,spam_can", "--steps", "3", "--no-forensics", *TINY],
    "eval": ["eval", "--policy", "ftodg", "--task", "skill2-reposition", "--objects", "cube,tuna_can,spam_can",
             "--max-steps", "3", "--envs", "2", "--set", "threads=1", "--no-progress", "--json"],
    "best-fixed": ["best-fixed", "--objects", "cube,tuna_can", "--levels", "2", "--max-steps", "3", "--envs", "2",
                   "--set", "threads=1", "--no-progress", "--json"],
}


class FakeObjects:
    """The per-object simulation of stress and eval, replaced: a made-up result per object (drops = its
    position in the call order, so a result read back shows which call made it), ``fail`` raising on the
    objects named in it (KeyboardInterrupt or an exception instance)."""

    def __init__(self, monkeypatch, fail: dict | None = None):
        self.calls: list[str] = []
        self.fail = fail or {}
        monkeypatch.setattr(stress_mod, "_stress_object", self._stress)
        monkeypatch.setattr(evaluate_mod, "_evaluate_object", self._evaluate)

    def _result(self, obj: str) -> dict:
        self.calls.append(obj)
        if obj in self.fail:
            raise self.fail[obj]
        return {"drops": len(self.calls), "goal_success_rate": 0.5, "goals_ended": 2, "goals_reached": 1,
                "mean_consecutive_successes": 1.0, "std": 0.0, "env_steps": 6}

    def _stress(self, task, method, policy, obj, *args, **kw):
        return {"summary": self._result(obj), "physics": {"physics_dt": 0.002}}

    def _evaluate(self, task, method, policy, obj, *args, **kw):
        return self._result(obj)


def _objects(command: str, res: dict) -> dict:
    """Object (or "level object") -> drops, from a command's JSON output."""
    if command == "best-fixed":
        return {f"{a} {o}": r["drops"] for a, level in res["levels"].items() for o, r in level.items()}
    return {o: r["drops"] for o, r in res["objects"].items()}


# ---- check before simulating ----------------------------------------------------------------------------
def test_an_impossible_object_fails_before_any_step_naming_it(tmp_path, monkeypatch, tsigl_cli):
    """The issue's case through the real command: under tsigl-safe the screen rejects every grasp of an
    object from a file (its screen on disk says so; its grasps are generated here), listed after a good
    object and before a malformed file. Both bad ones are named, in the list's order, before any step."""
    from tsigl.tasks import base, grasps
    from tsigl.tasks.grasp_screen import screen_file
    from tsigl.objects import object_file_id

    monkeypatch.setenv("TSIGL_CACHE", str(tmp_path / "cache"))
    slick = tmp_path / "slick.json"
    slick.write_text(json.dumps({**json.loads((EXAMPLES / "small_box.json").read_text()), "name": "slick"}))
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "torus", "size": [0.01], "mass": 0.03, "friction": 1.0}')
    ident = object_file_id(slick)
    # 2 grasps kept (6 candidates) instead of 8 (24): the same generation in a quarter of its time, filed
    # under the default grasps' name (the catalog's objects keep their packaged grasps and screens)
    few = grasps.GraspConfig(count=2)
    n = len(grasps.load_or_make_grasps(ident, cfg=few))
    (grasps.cache_dir() / grasps._key(ident, few, grasps.HandConfig())).rename(grasps.cache_dir() / grasps.grasp_file(ident))
    path = grasps.cache_dir() / screen_file(ident)
    path.write_text(json.dumps({"object": ident, "drops": [3] * n, "kept": []}))
    steps, real_step = [], base.Task.step
    monkeypatch.setattr(base.Task, "step", lambda self, a: steps.append(1) or real_step(self, a))
    out = tmp_path / "run"
    code, stdout, err = tsigl_cli("stress", "--method", "tsigl-safe", "--objects", f"cube,{slick},{bad}",
                                  "--steps", "3", "--no-forensics", "--out", str(out), *TINY)
    lines = err.strip().splitlines()
    assert code == 2 and stdout == "" and steps == [] and not out.exists(), err
    assert len(lines) == 2, err
    assert lines[0].startswith(f"error: object 'slick' ({ident}): every one of its {n} grasps dropped it under the "
                               "grasp screen")
    # what to try, as far as it applies to a three-finger skill-2 task
    assert lines[0].endswith("so no grasp is safe to start from. To try: its grasps unscreened (--set "
                             "grasp_screen=false; tsigl-safe's other settings stay), with a lower K_max where they "
                             "drop (--set k_max=...; the screen holds 2000 N/m whatever k_max is set); another "
                             "finger set (--set fingers=th,ff,mf,rf); a higher friction in its file (now 0.8; the "
                             "catalog's objects have 1)")
    assert lines[1] == f"error: object 'bad' ({bad}): unknown kind 'torus'; valid kinds: box, cylinder, mesh, sphere"
    # without the screen the same object runs
    code, stdout, err = tsigl_cli("stress", "--method", "tsigl-safe", "--set", "grasp_screen=false", "--objects",
                                  f"cube,{slick}", "--steps", "1", "--no-forensics", "--out", str(out), *TINY)
    assert code == 0 and list(json.loads(stdout)["objects"]) == ["cube", ident] and len(steps) == 2, err


def test_what_to_try_names_only_what_applies():
    from tsigl.tasks.grasp_screen import what_to_try
    from tsigl.tasks.registry import task_config

    box = str(EXAMPLES / "small_box.json")
    four = what_to_try(box, ("th", "ff", "mf", "rf"), task_config("skill3-reorient", method="tsigl-safe"))
    assert "another finger set" not in four  # reorientation needs all four fingers
    assert "the screen holds 25 N whatever k_max is set" in four and "tsigl-safe's other settings stay" in four
    # the screen of skill 3's task revision 1 held its own K_max
    first = what_to_try(box, ("th", "ff", "mf", "rf"), task_config("skill3-reorient-easy", method="tsigl-safe"))
    assert "the screen holds 10 N whatever k_max is set" in first
    paper = what_to_try(box, ("th", "ff", "mf"), task_config("skill2-reposition", grasp_screen=True))
    assert "(--set grasp_screen=false)" in paper and "--set fingers=th,ff,mf,rf" in paper


# ---- keep what finished, resume ---------------------------------------------------------------------------
@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_interrupted_run_keeps_its_first_object_and_resumes_from_it(command, tmp_path, monkeypatch, tsigl_cli):
    out = tmp_path / "run"
    args = [*COMMANDS[command], "--out", str(out)]
    first, second = ("-1.000 cube", "-1.000 tuna_can") if command == "best-fixed" else ("cube", "tuna_can")
    fake = FakeObjects(monkeypatch, fail={"tuna_can": KeyboardInterrupt()})
    code, stdout, err = tsigl_cli(*args)
    assert code == 130 and fake.calls == ["cube", "tuna_can"], err
    assert f"interrupted: 1 finished result(s) kept in {out}" in err and "--resume" in err
    printed = json.loads(stdout)  # --json: what finished, and what did not
    assert _objects(command, printed) == {first: 1} and printed["errors"] == {second: "interrupted"}
    assert json.loads((out / "result.json").read_text())["errors"] == {second: "interrupted"}
    assert [json.loads(line)["key"] for line in (out / FINISHED_FILE).read_text().splitlines()] == [first]

    fake = FakeObjects(monkeypatch)
    code, stdout, err = tsigl_cli(*args, "--resume")
    assert code == 0 and "errors" not in json.loads(stdout), err
    done = _objects(command, json.loads(stdout))
    assert done[first] == 1  # read back, not run again: the fake's first call now is tuna_can
    assert fake.calls == (["tuna_can", "cube", "tuna_can"] if command == "best-fixed" else ["tuna_can", "spam_can"])
    assert len(done) == (4 if command == "best-fixed" else 3) and f"{command}: results in {out}" in err


@pytest.mark.parametrize("command", list(COMMANDS))
def test_json_on_partial_failure_holds_the_finished_objects_and_errors(command, tmp_path, monkeypatch, tsigl_cli):
    FakeObjects(monkeypatch, fail={"tuna_can": ValueError("the simulation went unstable")})
    out = tmp_path / "run"
    code, stdout, err = tsigl_cli(*COMMANDS[command], "--out", str(out))
    assert code == 2
    res = json.loads(stdout)
    if command == "best-fixed":  # no best level without every evaluation
        assert set(_objects(command, res)) == {"-1.000 cube", "+1.000 cube"} and "best_action" not in res
        failed = ["-1.000 tuna_can", "+1.000 tuna_can"]
    else:
        assert _objects(command, res) == {"cube": 1, "spam_can": 3}  # the object after the failed one ran too
        failed = ["tuna_can"]
    assert res["errors"] == {k: "the simulation went unstable" for k in failed}
    assert json.loads((out / "result.json").read_text()) == res
    assert f"error: {failed[0]}: the simulation went unstable" in err.splitlines()
    assert f"the finished results are kept in {out}; --out {out} --resume runs the {len(failed)} that failed" in err


def test_a_real_resume_reuses_the_finished_object_and_refuses_changed_settings(tmp_path, monkeypatch, tsigl_cli):
    out = tmp_path / "run"
    base = ["stress", "--steps", "3", "--no-forensics", "--out", str(out), *TINY]
    code, stdout, err = tsigl_cli(*base, "--objects", "cube")
    assert code == 0, err
    cube = json.loads(stdout)["objects"]["cube"]
    assert cube["env_steps"] == 6
    ran = []
    real = stress_mod._stress_object
    monkeypatch.setattr(stress_mod, "_stress_object", lambda *a, **k: ran.append(a[3]) or real(*a, **k))
    code, stdout, err = tsigl_cli(*base, "--objects", "cube,tuna_can", "--resume")
    assert code == 0 and ran == ["tuna_can"], err
    res = json.loads(stdout)
    assert res["objects"]["cube"] == cube and res["total"]["env_steps"] == 12
    # other settings: refused, naming each field, before anything runs
    code, stdout, err = tsigl_cli(*base, "--objects", "cube", "--resume", "--seed", "2", "--set", "k_max=1500")
    assert code == 2 and stdout == "" and ran == ["tuna_can"]
    assert err.strip() == (f"error: '{out}' was made under other settings, so its results cannot be resumed: "
                           "seed 0 -> 2; task_overrides.k_max (unset) -> 1500.0; rerun with those settings, or "
                           "give another --out")
    # the same folder without --resume, and --resume without a folder
    code, _, err = tsigl_cli(*base, "--objects", "cube")
    assert code == 2 and err.strip() == f"error: '{out}' already holds a stress run; add --resume to continue it, " \
                                        "or give another --out"
    code, _, err = tsigl_cli("stress", "--objects", "cube", "--resume", *TINY)
    assert code == 2 and err.strip() == "error: --resume needs --out DIR, the folder of the run to continue"
    code, _, err = tsigl_cli(*COMMANDS["eval"], "--out", str(out), "--resume")
    assert code == 2 and f"'{out}' holds a 'stress' run, not a 'eval' one" in err


def test_a_command_without_out_keeps_its_results_in_a_new_folder(monkeypatch, tsigl_cli):
    import tsigl.runfolder as rf

    FakeObjects(monkeypatch)
    code, stdout, err = tsigl_cli(*COMMANDS["stress"])
    assert code == 0, err
    where = Path(err.strip().splitlines()[-1].removeprefix("stress: results in "))
    assert where.parent == rf.RESULTS_ROOT and where.name.startswith("stress-")
    assert json.loads((where / "result.json").read_text()) == json.loads(stdout)


def test_the_folder_itself(tmp_path):
    """Checked when made (nothing written), kept unit by unit, a line cut short by a kill run again."""
    f = ResultsFolder(tmp_path / "r", "stress", {"steps": 5, "task_overrides": {"k_max": 1.0}})
    assert not (tmp_path / "r").exists()
    f.start()
    calls = []

    def work(k):
        calls.append(k)
        if calls == ["a", "b"]:
            raise KeyboardInterrupt
        return {"v": k}

    assert f.run(["a", "b", "c"], work) == {"a": {"v": "a"}} and calls == ["a", "b"]
    with pytest.raises(Interrupted) as e:
        f.finish({"objects": {"a": {"v": "a"}}})
    assert e.value.result == {"objects": {"a": {"v": "a"}}, "errors": {"b": "interrupted"}}
    with open(tmp_path / "r" / FINISHED_FILE, "a") as fh:
        fh.write('{"key": "b", "resu')  # a process killed while writing
    again = ResultsFolder(tmp_path / "r", "stress", {"steps": 5, "task_overrides": {"k_max": 1.0}}, resume=True)
    again.start()
    assert again.run(["a", "b", "c"], work) == {x: {"v": x} for x in "abc"} and calls == ["a", "b", "b", "c"]
    assert set(ResultsFolder(tmp_path / "r", "stress", again.settings, resume=True).finished) == {"a", "b", "c"}
    assert settings_diff({"a": 1, "d": {"x": [1, 2]}}, {"a": 1, "d": {"x": (1, 3)}, "e": None}) == [
        "d.x [1, 2] -> [1, 3]", "e (unset) -> null"]
    # without a folder, an object's error is the caller's, as before
    with pytest.raises(ValueError, match="bad"):
        ResultsFolder(None, "stress", {}).run(["a"], lambda k: (_ for _ in ()).throw(ValueError("bad")))
