"""Adding a method is adding one record: done here on a copy of the package, with one file edited.

docs/architecture.md ("Adding a method") says the CLI, the experiments, the plots, the estimates and the filter
benchmark know a method from its record in ``tsigl/tasks/methods.py`` alone. This test adds a record to a copy
of the package, in that file only, and checks in a fresh interpreter that every table and the task see it.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import tsigl

RECORD = '''    Method("tsigl-tight", {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, "friction_mu": None,
                            "f_min": 6.0}, ("reposition",), "TSIGL, band from 6 N", style={"color": "k", "ls": ":"},
           speed_factor=0.8, benched=True),
'''

PROBE = r'''
import json, sys
import numpy as np
from tsigl.bench.filters import METHODS as BENCHED
from tsigl.experiments.catalog import METHOD_LABELS
from tsigl.experiments.estimate import METHOD_SPEED_FACTOR
from tsigl.rl.train import METHOD_PPO
from tsigl.tasks.methods import METHODS, METHOD_SKILLS
from tsigl.tasks.registry import make_task, methods_for_task, task_config
from tsigl.viz.plots import METHOD_STYLES

cfg = task_config("skill2-reposition", method="tsigl-tight", n_envs=2, seed=1, objects=("cube",), threads=1)
task = make_task("skill2-reposition", config=cfg)
task.reset()
r = task.step(np.zeros((2, task.num_actions)))
try:
    task_config("skill3-reorient", method="tsigl-tight")
    refused = ""
except ValueError as e:
    refused = str(e)
import tsigl
assert tsigl.__file__.startswith(sys.argv[1]), tsigl.__file__  # the copy, not the installed package
print(json.dumps({"methods": "tsigl-tight" in METHODS, "skills": METHOD_SKILLS["tsigl-tight"],
                  "label": METHOD_LABELS["tsigl-tight"], "style": METHOD_STYLES["tsigl-tight"],
                  "speed": METHOD_SPEED_FACTOR["tsigl-tight"], "benched": "tsigl-tight" in BENCHED,
                  "ppo": METHOD_PPO.get("tsigl-tight"), "task_methods": list(methods_for_task("skill2-reposition")),
                  "f_min": cfg.filter.f_min, "cbf_f_min": task.cbf.config.f_min,
                  "reward_finite": bool(np.isfinite(r.reward).all()), "refused": refused}))
'''


def test_a_method_added_as_one_record_reaches_every_table_and_the_task(tmp_path):
    pkg = Path(tsigl.__file__).resolve().parent
    copy = tmp_path / "tsigl"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    methods = copy / "tasks" / "methods.py"
    text = methods.read_text()
    anchor = "    # end-to-end: joint-position targets"
    assert anchor in text
    methods.write_text(text.replace(anchor, RECORD + anchor, 1))
    before = {p.relative_to(pkg): p.read_bytes() for p in pkg.rglob("*.py")}
    changed = [p for p, b in before.items() if (copy / p).read_bytes() != b]
    assert changed == [Path("tasks/methods.py")]  # one file edited
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "MUJOCO_GL": "egl"}
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["methods"] and got["skills"] == ["reposition"] and got["label"] == "TSIGL, band from 6 N"
    assert got["style"] == {"color": "k", "ls": ":"} and got["speed"] == 0.8 and got["benched"]
    assert got["ppo"] is None and "tsigl-tight" in got["task_methods"]
    assert got["f_min"] == 6.0 == got["cbf_f_min"] and got["reward_finite"]  # the filter runs its band
    assert "does not fit" in got["refused"] and "tsigl-tight" in got["refused"]
