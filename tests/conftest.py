"""Fixtures shared across the test folders: one tiny trained run for the tests that only read a run.

Evaluating, rendering and archiving need a finished run folder but not a particular training: training one
per test file cost several seconds each, so the whole session trains this one once. Tests whose point is
training itself (resume, SIGTERM, a method's gains, a PPO setting) still train their own.
"""

import sys

import pytest


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A finished 2-iteration skill-2 TSIGL run on the cube, seed 1, 16x16 MLPs, a checkpoint per iteration
    (model_0.pt, model_1.pt). These are the settings of tests/experiments/test_runner.py's ``_tiny``
    experiment, so an experiment folder holding a copy as runs/tsigl-s1 finds it finished and trains nothing.
    Read-only: a test that changes a run copies it first."""
    from tsigl.rl.train import PPOConfig, train

    out = tmp_path_factory.mktemp("tiny-run") / "tsigl-s1"
    train("skill2-reposition", "tsigl", envs=8, steps=32, seed=1, out=out, progress=False, threads=2,
          ppo=PPOConfig(hidden_dims=(16, 16), save_interval=1), objects=("cube",))
    return out


@pytest.fixture(scope="module")
def fresh_grasp_cache(tmp_path_factory):
    """An empty grasp cache for one test module: its grasps are generated, as on a user's first run."""
    mp = pytest.MonkeyPatch()
    mp.setenv("TSIGL_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(autouse=True)
def _results_in_tmp(tmp_path_factory, monkeypatch):
    """A command run without --out keeps its results in a new results/COMMAND-TIME folder: in a test, under the
    session's temporary folder, not in the checkout's results/."""
    import tsigl.runfolder

    monkeypatch.setattr(tsigl.runfolder, "RESULTS_ROOT", tmp_path_factory.getbasetemp() / "results")


@pytest.fixture
def tsigl_cli(monkeypatch, capsys):
    """``tsigl_cli(*args)`` runs ``tsigl ARGS`` in this process through the real entry point (``main()`` turns
    user errors into one line and exit code 2) and returns (exit code, stdout, stderr)."""
    from tsigl.cli import main

    def run(*args: str) -> tuple[int, str, str]:
        monkeypatch.setattr(sys, "argv", ["tsigl", *args])
        with pytest.raises(SystemExit) as e:
            main()
        out = capsys.readouterr()
        return e.value.code or 0, out.out, out.err

    return run
