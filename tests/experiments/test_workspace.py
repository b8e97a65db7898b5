"""``tsigl workspace``: ramped goals at a fixed gain, per grasp and direction, and what bounds each reach."""

import contextlib
import io
import json

import numpy as np
import pytest

from tsigl.experiments.workspace import MIN_LIMIT_LOAD, _at_limit, _rotvec, markdown, workspace
from tsigl.hand import constants as C
from tsigl.rotations import axis_angle_to_mat
from tsigl.tasks.grasps import load_or_make_grasps
from tsigl.tasks.skills import REVISION_1_FIELDS

#: one object, two directions, a 12 mm ramp: 16 envs, about 70 control steps; on grasp version 1, whose
#: abduction knuckles run out within it (version 2's follow it to the end: see the last test)
SMALL = ("--objects", "cube", "--directions", "+x,-x", "--distance", "0.012", "--set", "threads=1",
         "--set", "grasp_version=1", "--set", "goal_pos_range=0.004,0.004,0.002")


@pytest.fixture(scope="module")
def cube_x():
    """The CLI's JSON of the small run (module-scoped, so not through the function-scoped tsigl_cli)."""
    from tsigl.cli import main

    mp = pytest.MonkeyPatch()
    mp.setattr("sys.argv", ["tsigl", "workspace", *SMALL, "--json", "--no-progress"])
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            main()
        except SystemExit as e:
            assert not e.code
    mp.undo()
    return json.loads(buf.getvalue())


def test_reach_along_x_is_positive_finite_and_within_the_ramp(cube_x):
    assert cube_x["unit"] == "mm" and cube_x["kind"] == "translation" and cube_x["gain"] == 2000.0
    assert cube_x["task_settings"]["randomize"] is False and cube_x["lag"] == pytest.approx(2.5)
    grasps = cube_x["objects"]["cube"]["grasps"]
    assert len(grasps) == len(load_or_make_grasps("cube", version=1)) == 8
    for g in grasps:
        for d in ("+x", "-x"):
            r = g["directions"][d]
            # the hand moves the VF some mm either way, never past the goal by more than the lag
            assert 1.0 < r["reach"] <= 12.0 and np.isfinite(r["reach"])
            assert r["reach"] <= r["goal_at_stop"] + cube_x["lag"]
            if r["bound"] == "ramp end":
                assert r["goal_at_stop"] == pytest.approx(12.0) and r["error_at_stop"] <= cube_x["lag"]
            else:  # the stop rule: the error left the tolerance (no drop or lost contact in so short a ramp)
                assert r["error_at_stop"] > cube_x["lag"] and r["time"] > 0
    s = cube_x["objects"]["cube"]["summary"]
    assert s["+x"]["min_reach"] <= s["+x"]["median_reach"] <= s["+x"]["max_reach"]
    assert sum(s["-x"]["bounds"].values()) == 8


def test_a_joint_named_as_the_bound_is_at_its_range_in_the_model(cube_x):
    model = load_or_make_grasps("cube", version=1).models()[0]
    named = 0
    for g in cube_x["objects"]["cube"]["grasps"]:
        for r in g["directions"].values():
            if r["bound"] != "joint limit":
                continue
            name, side = r["joint"].split()
            lo, hi = model.jnt_range[model.joint(C.PREFIX + name).id]
            j = next(j for j in r["joints_at_limit"] if j["joint"] == name)
            # within 2 % of the range (at least 0.01 rad) of the limit it names, or past it, and loaded
            assert (hi - j["q"] if side == "high" else j["q"] - lo) <= max(0.02 * (hi - lo), 0.01), (name, j, lo, hi)
            assert j["load"] >= MIN_LIMIT_LOAD
            named += 1
    assert named > 0  # across the fingers, the knuckles' abduction range (+-0.35 rad) runs out


def test_the_markdown_names_every_direction_and_grasp(cube_x):
    text = markdown(cube_x)
    assert "| cube | +x |" in text and "| cube | -x |" in text
    rows = [line for line in text.splitlines() if line.startswith("| cube | ") and line.split("|")[2].strip().isdigit()]
    # one row per grasp, and the grasp summary's row (8 grasps, margins, tan θ)
    assert len(rows) == 9 and "joint margin at reset" in text
    summary = cube_x["objects"]["cube"]["grasp_summary"]
    assert summary["grasps"] == 8 and 0 <= summary["min_joint_margin"] <= summary["median_joint_margin"] <= 0.5
    assert 0 <= summary["median_tan_theta_max"] <= summary["max_tan_theta_max"]


def test_rotation_vectors_and_limits():
    axes = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0.6, 0.8]])
    angles = np.array([0.3, 1.2, 0.0])
    np.testing.assert_allclose(_rotvec(axis_angle_to_mat(axes, angles)), axes * angles[:, None], atol=1e-9)
    q = np.array([[[0.995, 0.5, -1.0]]])
    lo, hi, tol = np.zeros((1, 3)), np.ones((1, 3)), np.full((1, 3), 0.01)
    assert _at_limit(q, lo, hi, tol, np.ones((1, 3), bool)).tolist() == [[[1, 0, -1]]]


@pytest.mark.parametrize("args, message", [
    (("--task", "nope"), "unknown task"),
    (("--task", "skill1-grasp"), "sets no gains"),
    (("--objects", "nope"), "unknown object"),
    (("--directions", "+x,+w"), "directions"),
    (("--action", "1.5"), "action"),
    (("--speed", "-1"), "--speed"),
    (("--set", "n_envs=4"), "one per cached grasp"),
    (("--task", "skill3-reorient", "--method", "e2e"), "joint targets"),
])
def test_bad_input_is_one_line(tsigl_cli, args, message):
    code, out, err = tsigl_cli("workspace", *args)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and message in err


def test_the_library_refuses_objects_given_as_a_setting():
    with pytest.raises(ValueError, match="objects="):
        workspace("skill2-reposition", objects="cube", n_envs=4)


def test_version_2_grasps_push_towards_the_fingers_where_version_1_stalled():
    """Towards the fingers (-y) version 1's cube grasps stalled after 1-4 mm; version 2's reach 10.7 mm or
    more (docs/findings/workspace.md), so all follow an 8 mm ramp to its end, and none of version 1's does."""
    common = dict(objects="cube", directions=("-y",), distance=0.008, threads=1)
    new = workspace("skill2-reposition", **common)["objects"]["cube"]
    old = workspace("skill2-reposition", grasp_version=1, goal_pos_range=(0.004, 0.004, 0.002),
                    **common)["objects"]["cube"]
    assert [g["directions"]["-y"]["bound"] for g in new["grasps"]] == ["ramp end"] * 8
    assert all(g["directions"]["-y"]["reach"] < 5.0 for g in old["grasps"])
    # the grasp summary: joint margins at the reset, version 2 farther from every limit
    assert new["grasp_summary"]["min_joint_margin"] > old["grasp_summary"]["median_joint_margin"]


def test_a_stop_is_the_filters_only_where_the_hand_goes_further_without_it():
    """The spam can's version-2 grasps at K_max (skill 3's at its task revision 1). Skill 2: the paper's filter
    keeps about 0.9 of the gains at the -y stop, and with the filter off the same ramp goes further (as soft1,
    which has none, does); at +x it keeps them. tsigl-safe's rows cut far more and stop it sooner. Skill 3,
    -y: the filter cuts the gains at the stop too, but the tilt without it is no larger, so the stop stays a
    stall."""
    kw = dict(objects=("spam_can",), action=1.0, distance=0.02, threads=1)
    res = {m: workspace("skill2-reposition", method=m, directions=("-y", "+x"), **kw)["objects"]["spam_can"]
           for m in ("tsigl", "soft1", "tsigl-safe")}
    margin = 0.25  # a tenth of the lag, mm
    for m, r in res.items():
        for g in r["grasps"]:
            for d in ("-y", "+x"):
                x = g["directions"][d]
                assert 0.0 <= x["filter_share"] <= 1.0 and 0.0 <= x["gains_kept"] <= 1.0 + 1e-9
                if x["bound"] == "filter":
                    assert x["gains_kept"] < 0.95 and x["reach_without_filter"] > x["reach"] + margin, (m, d, x)
                if "reach_without_filter" in x and m == "tsigl":  # the ramp without the filter is soft1's
                    # (tsigl-safe's is not: its thumb is stiffer than soft1's in skill 2, revision 2)
                    soft = next(h for h in res["soft1"]["grasps"] if h["grasp"] == g["grasp"])["directions"][d]
                    assert x["reach_without_filter"] == pytest.approx(soft["reach"], abs=0.05), (m, d)
    assert all(g["directions"][d]["gains_kept"] == 1.0 and "reach_without_filter" not in g["directions"][d]
               for g in res["soft1"]["grasps"] for d in ("-y", "+x"))  # no filter, nothing cut, no rerun
    s = {m: r["summary"] for m, r in res.items()}
    assert s["tsigl"]["-y"]["bounds"].get("filter", 0) >= 1 and "filter" not in s["tsigl"]["+x"]["bounds"]
    assert s["soft1"]["-y"]["median_reach"] > s["tsigl"]["-y"]["median_reach"] + 1.0
    assert s["soft1"]["+x"]["median_reach"] == pytest.approx(s["tsigl"]["+x"]["median_reach"], abs=0.1)
    assert s["tsigl-safe"]["-y"]["bounds"] == {"filter": 8}
    assert s["tsigl-safe"]["-y"]["median_reach"] < s["tsigl"]["-y"]["median_reach"] - 2.0
    # skill 3's task revision 1 (K_max 10 N), the task the shipped workspace figures are of
    tilt = workspace("skill3-reorient", objects=("spam_can",), directions=("-y",), threads=1,
                     **REVISION_1_FIELDS["reorient"])["objects"]["spam_can"]
    for g in tilt["grasps"]:
        x = g["directions"]["-y"]
        assert x["bound"] == "stall" and x["reach_without_filter"] < x["reach"] + 0.01
    assert sum(g["directions"]["-y"]["gains_kept"] < 0.95 for g in tilt["grasps"]) >= 4  # the filter did cut
