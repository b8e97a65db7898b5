"""The probe scripts of examples/: the gain-rate bound of gain_rate_probe.py."""

from __future__ import annotations

import numpy as np
import pytest
from tests.scripts import load_script

from tsigl.tasks import base
from tsigl.tasks.registry import make_task


def test_gain_rate_bound_clips_k_rl_about_the_applied_gains_and_is_undone():
    probe = load_script("examples/gain_rate_probe.py")
    task = make_task("skill2-reposition", n_envs=2, threads=1, objects=("cube",), seed=1, k_max=8000.0)
    task.reset()
    task.K[:] = 3000.0
    up = np.ones((2, task.num_actions))  # +1: K_max = 8000 unbounded
    with probe.gain_rate_bound(500.0):
        np.testing.assert_allclose(task.gains_from_actions(up), 3500.0)
        np.testing.assert_allclose(task.gains_from_actions(-up), 2500.0)  # -1 would be 0
        np.testing.assert_allclose(task.gains_from_actions(0 * up), 3500.0)  # 4000, 1000 above K
    np.testing.assert_allclose(task.gains_from_actions(up), 8000.0)  # the task's own mapping is back
    assert base.Task.gains_from_actions.__name__ == "gains_from_actions"
    with probe.gain_rate_bound(0.0):
        np.testing.assert_allclose(task.gains_from_actions(-up), 0.0)  # 0: off
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="rate"):
            with probe.gain_rate_bound(bad):
                pass
    task.close()
