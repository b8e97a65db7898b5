"""``tsigl goals``: the goal distribution's statistics, against closed forms, an independent sample and the
figures issue 39 measured on the default tasks."""

import json
import math

import numpy as np
import pytest

from tsigl.tasks.goal_stats import goal_statistics
from tsigl.tasks.registry import task_config


def test_a_one_axis_box_matches_the_closed_form():
    # goals U(-a, a) along x only: |g - reset| is U(0, a), the difference of two goals is triangular on
    # [-2a, 2a], so P(|g1 - g2| <= d) = d/a - d²/(4a²) and its median is (2 - sqrt 2) a
    a, d = 0.004, 0.0025
    cfg = task_config("skill2-reposition", goal_pos_range=(a, 0.0, 0.0), delta=d, max_successes=2)
    s = goal_statistics(cfg, draws=200_000, seed=3)
    prev = d / a - d * d / (4 * a * a)
    assert s["draws"] == 200_000 and s["goals_per_episode"] == 2 and s["unit"] == "m"
    assert s["inside_delta_of_reset"] == pytest.approx(d / a, abs=0.005)
    assert s["inside_delta_of_previous"] == pytest.approx(prev, abs=0.006)
    # two goals an episode: half of them are first goals (against the reset), half are second goals
    assert s["inside_delta_at_draw"] == pytest.approx((d / a + prev) / 2, abs=0.005)
    assert s["median_step"] == pytest.approx((2 - math.sqrt(2)) * a, rel=0.01)
    # the quartiles of that triangular distribution: F(x) = q at x = 2a (1 - sqrt(1 - q))
    want = [2 * a * (1 - math.sqrt(1 - q)) for q in (0.25, 0.5, 0.75)]
    assert s["step_quartiles"] == pytest.approx(want, rel=0.015) and s["step_quartiles"][1] == s["median_step"]
    assert s["median_from_reset"] == pytest.approx(a / 2, rel=0.01)


def _angle_between_random_rotations(rng, n, max_angle):
    """An independent sampler: unit quaternions of uniform axes and U(0, max) angles, compared by 2 acos |q1.q2|."""
    def quats():
        axis = rng.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        half = rng.uniform(0, max_angle, n) / 2
        return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], 1)

    return 2 * np.arccos(np.clip(np.abs((quats() * quats()).sum(1)), 0, 1))


def test_reorientation_goals_match_an_independent_quaternion_sample():
    cfg = task_config("skill3-reorient", goal_rot_max=0.3, delta=0.1, goal_rot_axis_weights=(1, 1, 1))
    s = goal_statistics(cfg, draws=100_000, seed=1)
    ref = _angle_between_random_rotations(np.random.default_rng(7), 200_000, 0.3)
    assert s["unit"] == "rad" and s["goal_rot_max"] == 0.3
    assert s["inside_delta_of_reset"] == pytest.approx(0.1 / 0.3, abs=0.006)  # the angle is U(0, 0.3)
    assert s["median_step"] == pytest.approx(np.median(ref), rel=0.01)
    assert s["inside_delta_of_previous"] == pytest.approx((ref <= 0.1).mean(), abs=0.006)


def test_the_version_1_tasks_give_the_figures_issue_39_measured():
    from tsigl.tasks.skills import SKILL2_REPOSITION, SKILL3_REORIENT, preset_of_version

    s2 = goal_statistics(preset_of_version(SKILL2_REPOSITION, 1))
    assert s2["delta"] == 0.0025 and s2["goal_pos_range"] == [0.004, 0.004, 0.002]
    assert s2["median_step"] == pytest.approx(0.0044, abs=0.0001)
    assert s2["inside_delta_of_reset"] == pytest.approx(0.24, abs=0.01)
    s3 = goal_statistics(preset_of_version(SKILL3_REORIENT, 1))
    assert s3["delta"] == 0.1 and s3["goal_rot_max"] == 0.12
    assert s3["median_step"] == pytest.approx(0.087, abs=0.001)
    assert s3["inside_delta_of_reset"] == pytest.approx(0.83, abs=0.01)
    assert s3["inside_delta_of_previous"] == pytest.approx(0.62, abs=0.01)
    # fifty goals an episode, one against the reset: the share at the draw is nearly the previous-goal share
    assert s3["inside_delta_at_draw"] == pytest.approx((s3["inside_delta_of_reset"] + 49 * s3["inside_delta_of_previous"])
                                                       / 50, abs=0.002)


def test_the_default_skill2_goals_need_motion():
    s2 = goal_statistics(task_config("skill2-reposition"))
    assert s2["goal_pos_range"] == [0.0095] * 3 and s2["goal_pos_offset"] == [0.0] * 3
    # uniform on ±9.5 mm per axis: the median distance between two draws is 12.6 mm, 5 δ
    assert s2["median_step"] == pytest.approx(0.01256, abs=0.0001) and s2["median_step"] >= 3 * s2["delta"]
    assert s2["inside_delta_at_draw"] < 0.01


def test_the_draws_are_seeded():
    cfg = task_config("skill2-reposition")
    assert goal_statistics(cfg, draws=5000, seed=4) == goal_statistics(cfg, draws=5000, seed=4)
    assert goal_statistics(cfg, draws=5000, seed=4) != goal_statistics(cfg, draws=5000, seed=5)
    with pytest.raises(ValueError, match="draws"):
        goal_statistics(cfg, draws=1)


def test_the_cli_prints_the_fields_and_one_line_errors(tsigl_cli):
    code, out, _ = tsigl_cli("goals", "--task", "skill3-reorient", "--draws", "5000", "--seed", "2", "--json",
                             "--set", "goal_rot_max=0.5")
    s = json.loads(out)
    assert code == 0
    assert {"median_step", "delta", "inside_delta_at_draw", "inside_delta_of_reset", "draws", "seed"} <= set(s)
    assert s["delta"] == 0.1 and s["goal_rot_max"] == 0.5 and s["draws"] == 5000 and s["seed"] == 2
    assert s["inside_delta_of_reset"] == pytest.approx(0.2, abs=0.02)
    for args in (("--task", "nope"), ("--set", "bogus=1"), ("--set", "goal_rot_max=-1"), ("--draws", "0")):
        code, out, err = tsigl_cli("goals", *args)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and err.startswith("error: "), args
