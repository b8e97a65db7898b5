"""The training curves: the per-goal success rate beside the success EMA, as numbers and as a figure panel."""

import math

import numpy as np

from tsigl.experiments.kinds.training import goal_rate_curve
from tests.scripts import load_script


def test_goal_rate_curve_is_the_trailing_mean_of_the_logged_rates():
    rows = [{"goal_success_rate": None}, {"goal_success_rate": 0.5}, {"goal_success_rate": 1.0},
            {"goal_success_rate": 0.0}, {"goal_success_rate": 0.9}]
    got = goal_rate_curve(rows, window=3)
    assert math.isnan(got[0])  # no goal ended yet
    assert got[1:] == [0.5, 0.75, 0.5, (1.0 + 0.0 + 0.9) / 3]
    # a schedule that aliases the EMA (episodes ending in step) leaves the rate flat
    flat = goal_rate_curve([{"goal_success_rate": 0.95}] * 200)
    assert np.allclose(flat, 0.95)


def test_the_training_figure_gets_the_rate_panel(tmp_path):
    import matplotlib.image as mpimg

    from tsigl.viz.plots import plot_training_comparison

    steps = [16, 32, 48]
    c = {"steps": steps, "n": 1, **{f"{k}_{s}": [1.0, 2.0, 3.0] for k in ("ema", "drops") for s in ("mean", "lo", "hi")}}
    plot_training_comparison({"tsigl": c}, tmp_path / "two.png")
    plot_training_comparison({"tsigl": {**c, "rate_mean": [0.9, 0.95, 0.97], "rate_lo": [0.9, 0.94, 0.96],
                                        "rate_hi": [0.9, 0.96, 0.98]}}, tmp_path / "three.png")
    two, three = mpimg.imread(tmp_path / "two.png"), mpimg.imread(tmp_path / "three.png")
    assert three.shape[1] > 1.3 * two.shape[1]  # 14 inches wide against 10: the third panel is there


def test_the_shipped_curves_show_the_schedule_in_the_ema_not_in_the_rate(capsys):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    mod = load_script("docs/findings/curve_aliasing.py")
    mod.main([str(root / "reference-results" / "ablation-skill2-paper" / "runs" / "tsigl-s1")])
    out = capsys.readouterr().out
    ema, rate = (float(out.split(k)[1].split()[0]) for k in ("varies by ", "q/(1-q) by "))
    period = int(out.split("(")[1].split()[0])
    assert ema > 2 * rate  # the EMA swings with the episodes, the per-goal rate much less
    assert 1000 < period < 2500  # the 50-success episodes' length in control steps


def test_every_unnamed_curve_of_a_comparison_has_its_own_look():
    """Past the ten default colours the line style changes, so a 12-run study does not repeat runs 1-2."""
    from tsigl.viz.plots import METHOD_STYLES, _style

    looks = [(_style(f"run {k}", k)["color"], _style(f"run {k}", k)["ls"]) for k in range(40)]
    assert len(set(looks)) == 40
    assert looks[0] == ("C0", "-") and looks[10] == ("C0", "--") and looks[11] == ("C1", "--")
    assert _style("tsigl", 12) == METHOD_STYLES["tsigl"]  # a method keeps its colour wherever it is drawn
