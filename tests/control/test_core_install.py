"""The core install: ``tsigl.control`` imports and filters with numpy and daqp alone.

Building a fresh venv per test run is too slow, so a fresh interpreter refuses to import every optional
dependency instead (MuJoCo, torch, gymnasium, rsl_rl, matplotlib, typer, ...), as if they were absent.
"""

import subprocess
import sys
import textwrap
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "own_hand.py"
OPTIONAL = ("mujoco", "torch", "gymnasium", "gymnasium_robotics", "rsl_rl", "tensordict", "tensorboard",
            "matplotlib", "imageio", "imageio_ffmpeg", "typer", "tqdm", "ray")


def test_the_filter_runs_without_any_optional_dependency():
    code = textwrap.dedent(f"""
        import importlib.abc, runpy, sys

        class Absent(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {OPTIONAL!r}:
                    raise ModuleNotFoundError(f"No module named {{name!r}} (blocked)", name=name)
                return None

        sys.meta_path.insert(0, Absent())
        import numpy as np
        import tsigl
        from tsigl.control.cbf import CBFConfig, CBFFilter
        from tsigl.control.cbf_qp import solve_cbf_qp, solve_cbf_qp_reference
        from tsigl.control.ftodg import FTODGConfig, HandState, ftodg_apply, ftodg_terms

        # a hand-made case: three fingers pressing a point from 120 degrees apart, unit Jacobians
        ang = np.radians([-90.0, 30.0, 150.0])
        tips = 0.03 * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], -1)[None]
        J = np.broadcast_to(np.eye(3), (1, 3, 3, 3)).copy()
        state = HandState(tips=tips, J=J, qd=np.zeros((1, 3, 3)))
        fcfg = FTODGConfig(fingers=("a", "b", "c"), vf_frame_fingers=("b", "c", "a"), f_d=200.0)
        terms = ftodg_terms(state, fcfg, x_d=np.array([0.02, 0.0, 0.0]))
        ccfg = CBFConfig(skill="reposition", f_min=2.0, f_max=10.0, k_max=1000.0)
        k_rl = np.full((1, 3, 3), 1000.0)  # every gain at K_max: pushes finger a past the band's top
        res = CBFFilter(ccfg, fcfg)(k_rl, state, terms)
        f = res.force_after
        assert res.changed.all() and f.min() >= 2.0 - 1e-9 and f.max() <= 10.0 + 1e-9, f
        # the exact solver agrees with DAQP on it
        args = (k_rl, res.a, res.b, 2.0, 10.0, 0.0, 1000.0, 1e-6, 1e3)
        assert np.allclose(solve_cbf_qp(*args)[0], solve_cbf_qp_reference(*args)[0], atol=1e-7)
        u = ftodg_apply(state, terms, P=res.K).u
        assert u.shape == (1, 3, 3)
        sys.argv = ["own_hand.py", "--envs", "3"]
        runpy.run_path({str(EXAMPLE)!r}, run_name="__main__")
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in {OPTIONAL!r})
        print("ok", loaded)
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "ok []"
    assert "K_RL outside the band" in res.stdout  # the example ran


def test_nothing_is_set_at_import():
    """Importing any module of the package changes no process-wide state (threads, environment, backends)."""
    code = textwrap.dedent("""
        import os, sys
        # what the libraries themselves set when imported (mujoco sets PYOPENGL_PLATFORM, torch's compiler
        # its cache folder) is theirs: import them first
        import gymnasium, gymnasium_robotics, matplotlib, mujoco, rsl_rl.runners, tensordict, torch, tqdm, typer
        env, threads, backend = dict(os.environ), torch.get_num_threads(), matplotlib.get_backend()
        import tsigl, tsigl.cli, tsigl.control.cbf, tsigl.rl.train, tsigl.rl.gym_env, tsigl.viz.plots
        import tsigl.experiments.runner, tsigl.experiments.claims
        changed = sorted(k for k in set(env) | set(os.environ) if env.get(k) != os.environ.get(k))
        print(changed, torch.get_num_threads() == threads, matplotlib.get_backend() == backend)
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[] True True"


def test_a_command_of_a_missing_extra_names_the_extra():
    code = textwrap.dedent("""
        import importlib.abc, sys

        class Absent(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "mujoco":
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None

        sys.meta_path.insert(0, Absent())
        sys.argv = ["tsigl", "bench", "physics", "--envs", "1"]
        from tsigl.cli import main
        main()
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.strip() == (
        "error: this command needs mujoco, from tsigl's 'sim' extra: pip install 'tsigl[sim]'"), res.stderr
