"""The Shadow Hand's tasks behave as recorded: observations, rewards and dones of seeded steps for every
method (``tests/fingerprint.py`` says how they were recorded and when to record again)."""

from __future__ import annotations

import numpy as np
import pytest

from tests import fingerprint as fp


@pytest.fixture(scope="module")
def recorded():
    with np.load(fp.FILE) as f:
        return {k: f[k] for k in f.files}


def test_every_method_and_task_is_recorded(recorded):
    from tsigl.tasks.registry import methods_for_task, task_names

    cases = fp.cases()
    assert {t for t, _ in cases} == set(task_names())
    assert {m for _, m in cases} == {m for t in task_names() for m in methods_for_task(t)}
    assert {k.rsplit("/", 1)[0] for k in recorded} == {f"{t}/{m}" for t, m in cases}


@pytest.mark.parametrize(("task", "method"), fp.cases())
def test_seeded_steps_are_as_recorded(recorded, task, method):
    got = fp.rollout(task, method)
    for k, v in got.items():
        want = recorded[f"{task}/{method}/{k}"]
        assert v.shape == want.shape, (k, v.shape, want.shape)
        if k == "done":
            assert np.array_equal(v, want)
        else:  # the same wheel on another CPU may differ in the last bits, not more
            np.testing.assert_allclose(v, want, rtol=1e-5, atol=1e-6, err_msg=f"{task} {method} {k}")
    assert np.isfinite(got["obs"]).all() and np.abs(np.diff(got["obs"], axis=0)).max() > 0  # it moved
