"""The paper's studies as one command each: ``tsigl experiment NAME --out results/NAME``.

============================ ========================================================= ===============
experiment                   what it runs                                              paper
============================ ========================================================= ===============
``grasp-force``              Skill 1 (ramp to slip, 4.6 N pulse) on every object       §4.2.1, Fig. 4
``ablation-skill2``          tsigl vs soft1, soft2, soft3 trained on skill2-reposition §4.2.2, Fig. 5
``e2e-skill3``               tsigl vs e2e, e2e-nograv trained on skill3-reorient       §4.2.3, Fig. 7b
``e2e-skill3-easy``          the same on skill3-reorient-easy (δ 0.4 rad, T 5 s)       §4.2.3, Fig. 7c
``deploy``                   trained TSIGL vs fixed-gain FTODG (mid gains and K_max),   §4.2.4, Fig. 8
                             skills 2 and 3, on the four evaluation objects
``step-response``            one orientation step on the tuna can, TSIGL vs FTODG      §4.2.4, Fig. 9
============================ ========================================================= ===============

Every experiment folder holds:

- ``meta.json``: the command (and argv when run from the CLI), start/end times and wall time of every
  session, package versions, the plan and the time estimate;
- ``summary.json``: our numbers, the paper's beside them (from :mod:`tsigl.experiments.paper`, with
  sources), the tables, and the list of figures and data files (what ``tsigl report`` reads);
- ``table.md``: the tables of ``summary.json`` in markdown;
- ``*.png``: figures in the style of the paper's plots;
- ``data/``: raw data as CSV/JSON (per-run metrics converted from ``metrics.jsonl``, curves aggregated
  over seeds, evaluation results, traces);
- ``runs/<method>-s<seed>/`` (``runs/<skill>-<method>-s<seed>/`` for deploy and step-response, which
  train two or one skills): the training runs, as written by :func:`tsigl.rl.train.train`.

Resume: a run is finished when its final checkpoint (``model_<iterations-1>.pt``) exists; finished runs
are skipped, unfinished ones continue with ``train(..., resume=True)`` from their newest checkpoint.
Evaluations, step responses and Skill 1 results are cached in ``data/`` with the settings (and the
checkpoint) that produced them, and redone only when those change.

Time estimates come from :data:`SPEED_TABLE`, env-steps/s we measured on this 2-core machine (see its
docstring), unless the run itself, or else other seeds of its method in the same folder, already logged
a speed (then their median is used), or ``calibrate=True`` asks for a short timed training run per task
first. Each estimate says its source.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as _dt
import json
import math
import os
import platform
import shlex
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tsigl import jsonio
from tsigl.experiments import paper
from tsigl.rotations import axis_angle_to_mat

try:
    import fcntl
except ImportError:  # no advisory file locks on this platform: calls on one folder should then not overlap
    fcntl = None

Log = Callable[[str], None]


# ---- experiment definitions ----------------------------------------------------------------------
@dataclass(frozen=True)
class Experiment:
    """One of the paper's studies."""

    name: str
    kind: str
    """"grasp" (Skill 1, no training), "training" (methods compared on one task), "deploy" or "step"."""
    title: str
    paper_figure: str
    """Where the paper shows it."""
    task: str | None = None
    """The training task of a "training" experiment."""
    methods: tuple[str, ...] = ()
    """Methods compared (a "training" experiment), each a key of tsigl.tasks.base.METHODS."""
    default_steps: int | None = None
    """The paper's budget, control steps per env (40k for skill 2, 25k for skill 3)."""
    description: str = ""


#: skill key -> (training task, the paper's budget in control steps per env)
DEPLOY_TASKS: dict[str, tuple[str, int]] = {
    "skill2": ("skill2-reposition", 40000),
    "skill3": ("skill3-reorient", 25000),
}

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    Experiment("grasp-force", "grasp", "Skill 1: precision grasp under an external force", "§4.2.1, Fig. 4",
               description="FTODG only (no RL), gravity on: a force ramped from 0.1 N until the object slips "
                           "(> 5 mm relative to the tips) along ±x, ±y, ±z, and a 4.6 N pulse from 0.58 s to "
                           "1.25 s, on the training and evaluation objects."),
    Experiment("ablation-skill2", "training", "Skill 2 ablation: CBF filter vs soft penalties", "§4.2.2, Fig. 5",
               task="skill2-reposition", methods=("tsigl", "soft1", "soft2", "soft3"), default_steps=40000,
               description="VF reposition (δ 2.5 mm, T 4 s). Soft 1 replaces the CBF filter by a penalty, "
                           "Soft 2 triples the drop penalty, Soft 3 raises γ."),
    Experiment("e2e-skill3", "training", "Skill 3: TSIGL vs end-to-end learning", "§4.2.3, Fig. 7(b)",
               task="skill3-reorient", methods=("tsigl", "e2e", "e2e-nograv"), default_steps=25000,
               description="Object reorientation (δ 0.1 rad, T 4 s) against joint-position-target end-to-end "
                           "RL with gravity and with zero gravity."),
    Experiment("e2e-skill3-easy", "training", "Simplified Skill 3: TSIGL vs end-to-end learning", "§4.2.3, Fig. 7(c)",
               task="skill3-reorient-easy", methods=("tsigl", "e2e", "e2e-nograv"), default_steps=25000,
               description="The simplified reorientation task (δ 0.4 rad, T 5 s)."),
    Experiment("safety-skill2", "training", "Skill 2: the paper's CBF vs our safer filters (not in the paper)",
               "not in the paper", task="skill2-reposition", methods=("tsigl", "tsigl-friction", "tsigl-safe"),
               default_steps=40000,
               description="Our extensions, same Skill 2 training: the paper's force band alone (tsigl); with "
                           "friction-pyramid rows added, each commanded tip force within μ = 0.5 of the grasp "
                           "direction, solved by DAQP (tsigl-friction); and that filter applied at every "
                           "physics step instead of once per policy step (tsigl-safe). Drops under the paper's "
                           "filter came with tangential/normal force ratios above the tip friction, and with "
                           "forces leaving the band between two policy steps."),
    Experiment("deploy", "deploy", "Deployment: trained TSIGL vs fixed-gain FTODG", "§4.2.4, Fig. 8",
               methods=("tsigl",), default_steps=None,
               description="Mean consecutive successes at the first reset of each env, per evaluation "
                           "object, for Skill 2 (skill2-reposition) and Skill 3 (skill3-reorient). FTODG: "
                           "every action 0, i.e. mid-range gains, through the same CBF filter; FTODG at K_max "
                           "(ours): every action 1, a policy with nothing learnt."),
    Experiment("step-response", "step", "Step response: one orientation step on the tuna can", "§4.2.4, Fig. 9",
               methods=("tsigl",), default_steps=DEPLOY_TASKS["skill3"][1],
               description="The object's orientation error after one fixed goal rotation, trained Skill 3 "
                           "TSIGL vs fixed-gain FTODG."),
)}

METHOD_LABELS: dict[str, str] = {
    "tsigl": "TSIGL",
    "tsigl-friction": "TSIGL + friction rows (ours)",
    "tsigl-safe": "TSIGL + friction rows at the physics rate (ours)",
    "soft1": "Soft 1 (penalty)",
    "soft2": "Soft 2 (penalty, r_drop x3)",
    "soft3": "Soft 3 (penalty, higher γ)",
    "e2e": "End-to-end (joint targets)",
    "e2e-nograv": "End-to-end, zero gravity",
    "ftodg": "FTODG (fixed gains)",
}

SPEED_TABLE: dict[str, dict[str, float]] = {
    "skill2-reposition": {"train": 265.0, "eval": 307.0},
    "skill3-reorient": {"train": 261.0, "eval": 291.0},
    "skill3-reorient-easy": {"train": 261.0, "eval": 291.0},
}
"""Env-steps/s of TSIGL measured on this 2-core machine with ``train(task, 'tsigl', envs=96, steps=48)``,
default PPO, third iteration, while other jobs kept the load average at 2-3: "train" = collection +
update, "eval" = collection only. skill3-reorient-easy differs from skill3-reorient in δ and T only, so it
takes the skill 3 figures. At a load average of 5 the same runs measured 85-95 env-steps/s (about 3x
slower): the estimate prints the current load, and ``--calibrate`` measures the speed now instead."""

METHOD_SPEED_FACTOR: dict[str, float] = {"soft1": 1.2, "soft2": 1.2, "soft3": 1.2, "e2e": 0.9, "e2e-nograv": 0.9}
"""Speed of a method relative to TSIGL on the same task: medians of the logged iterations of the paper-budget
runs (96 envs, ``--threads 1``, a second run on the other core). Skill 2: soft1 441, soft2 461, soft3 463
vs TSIGL 380 env-steps/s (the soft methods skip the CBF QP); skill 3: e2e 352 and e2e-nograv 333 vs TSIGL
379 (the end-to-end task tracks 22 joint targets with PD torques and builds a longer observation)."""

#: Skill 1 cost: wall seconds per simulated second of the 6-direction batch (cuboid, 19.2 s simulated
#: in 18.7 s at the default config; 5.4 s in 5.2 s at ramp_rate 10 / ramp_max 12), measured here.
GRASP_WALL_PER_SIM_S = 0.98


# ---- configuration -------------------------------------------------------------------------------
def parse_seeds(text: str) -> tuple[int, ...]:
    """"1,2,3" -> (1, 2, 3). Raises a one-line ValueError for anything else."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        seeds = tuple(int(p) for p in parts)
    except ValueError:
        seeds = ()
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"bad seed list {text!r}: give distinct comma-separated integers >= 0, e.g. 1,2,3")
    return seeds


def parse_runs(text: str) -> tuple[tuple[str, str], ...]:
    """"skill2=PATH,skill3=PATH" (a skill may repeat, one run per seed) -> ((skill, path), ...)."""
    out = []
    for item in (p.strip() for p in str(text).split(",") if p.strip()):
        skill, sep, path = item.partition("=")
        if not sep or skill.strip() not in DEPLOY_TASKS or not path.strip():
            raise ValueError(f"bad --runs item {item!r}: use SKILL=PATH with SKILL one of {', '.join(DEPLOY_TASKS)}")
        out.append((skill.strip(), path.strip()))
    return tuple(out)


def _check_name(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; valid experiments: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run. Defaults are the paper's: 96 envs, its step budgets, seeds 1 and 2."""

    name: str
    """Experiment name, one of :data:`EXPERIMENTS`."""
    seeds: tuple[int, ...] = (1, 2)
    """Training seeds; one run per method and seed."""
    steps: int | None = None
    """Control steps per env of every training run (rounded up to whole rollouts); None = the paper's
    budget (skill 2: 40000, skill 3: 25000)."""
    envs: int = 96
    """Parallel environments of every training run."""
    out: str | None = None
    """Experiment folder; None = results/NAME."""
    methods: tuple[str, ...] | None = None
    """Restrict a training experiment to these of its methods; None = all of them."""
    objects: str | tuple[str, ...] = "all"
    """grasp-force: objects to test ("all" = the training and evaluation objects, or names)."""
    runs: tuple[tuple[str, str], ...] = ()
    """deploy / step-response: reuse these trained runs, (skill, run folder), instead of training."""
    eval_envs: int | None = None
    """Environments per object in evaluations; None = ``envs``."""
    eval_max_steps: int | None = None
    """Cap on control steps per object in evaluations; None = until every env has reset once."""
    eval_seed: int = 1000
    """Seed of the evaluation tasks (the same for both policies)."""
    step_envs: int = 8
    """step-response: envs that run the same goal step (randomized physics); the plot shows their mean."""
    step_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """step-response: axis of the goal rotation, world frame (our choice: the palm normal)."""
    step_angle: float = 0.25
    """step-response: angle of the goal rotation, rad (inside the 0.3 rad training range)."""
    step_time: float = 4.0
    """step-response: how long the step is followed, s (the paper's T)."""
    threads: int | None = None
    """Simulator threads (None = every core)."""
    calibrate: bool = False
    """Measure env-steps/s with a short timed training run per task before estimating the time."""
    progress: bool = True
    """Show tqdm progress bars (across runs and, inside training, across steps)."""
    ppo: Any = None
    """API hook: a :class:`tsigl.rl.train.PPOConfig` used as the base of every run (e.g. a tiny network
    in tests); None = the paper's PPO settings. Recorded in meta.json."""
    grasp: Any = None
    """API hook: a :class:`tsigl.experiments.grasp_test.GraspTestConfig`; None = its defaults."""
    task_overrides: tuple[tuple[str, Any], ...] = ()
    """API hook: TaskConfig fields set in every training run, evaluation and step response, as (name,
    value) pairs (e.g. (("objects", ("cube",)),) in tests); evaluations keep their own objects."""

    def __post_init__(self) -> None:
        exp = _check_name(self.name)
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if not self.seeds or any(not isinstance(s, int) or s < 0 for s in self.seeds) \
                or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"bad seeds {self.seeds!r}: give distinct integers >= 0")
        for fname in ("steps", "envs", "eval_envs", "eval_max_steps", "step_envs", "threads"):
            v = getattr(self, fname)
            if v is not None and (not isinstance(v, int) or v < 1):
                raise ValueError(f"{fname} must be a positive integer, got {v!r}")
        if not (math.isfinite(self.step_angle) and self.step_angle > 0 and self.step_time > 0):
            raise ValueError("step_angle and step_time must be > 0")
        if len(self.step_axis) != 3 or not np.linalg.norm(self.step_axis) > 0:
            raise ValueError(f"step_axis must be a non-zero 3-vector, got {self.step_axis}")
        if self.methods is not None:
            object.__setattr__(self, "methods", tuple(self.methods))
            bad = [m for m in self.methods if m not in exp.methods]
            if bad or not self.methods:
                raise ValueError(f"experiment {self.name!r} compares methods {', '.join(exp.methods) or '(none)'}; "
                                 f"got {', '.join(self.methods) or 'none'}")
        object.__setattr__(self, "runs", tuple(tuple(r) for r in self.runs))
        object.__setattr__(self, "task_overrides", tuple(tuple(kv) for kv in self.task_overrides))
        if self.task_overrides:
            from tsigl.tasks.registry import task_config

            task_config("skill2-reposition", **dict(self.task_overrides))  # unknown fields raise here
        for skill, _ in self.runs:
            if skill not in DEPLOY_TASKS:
                raise ValueError(f"unknown skill {skill!r} in runs; valid: {', '.join(DEPLOY_TASKS)}")
        if self.runs and exp.kind not in ("deploy", "step"):
            raise ValueError(f"runs= (reusing trained runs) applies to deploy and step-response, not {self.name}")

    @property
    def experiment(self) -> Experiment:
        return EXPERIMENTS[self.name]

    @property
    def out_dir(self) -> Path:
        return Path(self.out or Path("results") / self.name)

    def command(self) -> str:
        """The ``tsigl experiment`` command line equivalent to this config (API-only hooks noted)."""
        a = ["tsigl", "experiment", self.name]
        if self.experiment.kind != "grasp":
            a += ["--seeds", ",".join(map(str, self.seeds))]
            if self.steps is not None:
                a += ["--steps", str(self.steps)]
            a += ["--envs", str(self.envs)]
        a += ["--out", str(self.out_dir)]
        if self.methods is not None:
            a += ["--methods", ",".join(self.methods)]
        if self.experiment.kind == "grasp" and self.objects != "all":
            a += ["--objects", self.objects if isinstance(self.objects, str) else ",".join(self.objects)]
        if self.runs:
            a += ["--runs", ",".join(f"{s}={p}" for s, p in self.runs)]
        for opt, v in (("--eval-envs", self.eval_envs), ("--eval-max-steps", self.eval_max_steps),
                       ("--threads", self.threads)):
            if v is not None:
                a += [opt, str(v)]
        if self.calibrate:
            a.append("--calibrate")
        return " ".join(shlex.quote(x) for x in a)

    def api_overrides(self) -> dict[str, Any]:
        """Settings that have no CLI flag (ppo, grasp, step_* fields when changed), for meta.json."""
        from tsigl.experiments.grasp_test import GraspTestConfig
        from tsigl.rl.train import PPOConfig

        out: dict[str, Any] = {}
        for key, value, default in (("ppo", self.ppo, PPOConfig()), ("grasp", self.grasp, GraspTestConfig())):
            if value is not None:  # only the fields that differ from the defaults
                new, old = _jsonable(dataclasses.asdict(value)), _jsonable(dataclasses.asdict(default))
                out[key] = {k: v for k, v in new.items() if old.get(k) != v}
        if self.task_overrides:
            out["task_overrides"] = _jsonable(dict(self.task_overrides))
        base = ExperimentConfig(self.name)
        for f in ("eval_seed", "step_envs", "step_axis", "step_angle", "step_time"):
            if getattr(self, f) != getattr(base, f):
                out[f] = getattr(self, f)
        return out


# ---- plan ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunJob:
    """One training run (or a reused one)."""

    key: str
    """Folder name under runs/ and label in data/: "<method>-s<seed>" or "<skill>-<method>-s<seed>"."""
    task: str
    method: str
    seed: int
    steps: int
    envs: int
    ppo: Any
    dir: Path
    reused: bool = False
    skill: str | None = None

    @property
    def iterations(self) -> int:
        return max(1, math.ceil(self.steps / self.ppo.num_steps_per_env))

    @property
    def final_checkpoint(self) -> Path:
        return self.dir / f"model_{self.iterations - 1}.pt"


@dataclass
class Plan:
    config: ExperimentConfig
    runs: list[RunJob] = field(default_factory=list)
    evals: list[dict[str, Any]] = field(default_factory=list)
    """deploy: {"skill", "task", "policy", "run" (RunJob or None), "file"}."""
    steps: list[dict[str, Any]] = field(default_factory=list)
    """step-response: {"policy", "run", "file"}."""
    objects: tuple[str, ...] = ()
    """grasp-force objects."""

    @property
    def out(self) -> Path:
        return self.config.out_dir


def _methods_available() -> tuple[str, ...]:
    from tsigl.tasks.base import METHODS

    return tuple(METHODS)


def _ppo_for(cfg: ExperimentConfig, method: str):
    """The run's PPO settings: ``cfg.ppo`` (or the paper's) with the method's own (Soft 3's γ; train.METHOD_PPO)."""
    from tsigl.rl.train import method_ppo

    return method_ppo(method, cfg.ppo)


def _existing_iterations(d: Path) -> int:
    """Iterations completed by the newest checkpoint in run folder ``d`` (0 if none)."""
    from tsigl.rl.train import latest_checkpoint

    ck = latest_checkpoint(d) if d.exists() else None
    return 0 if ck is None else int(ck.stem.split("_")[1]) + 1


def _check_run_dir(job: RunJob, cfg: ExperimentConfig) -> None:
    """A run folder left by an earlier call must hold the same run; raise before any work if not.

    The task settings are compared as ``tsigl train --resume`` compares them, so a folder trained under
    other defaults (an older goal range, say) is refused rather than silently reused as finished.
    """
    from tsigl.rl.train import check_same_task
    from tsigl.tasks.registry import task_config

    cfg_path = job.dir / "config.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        mine = {"task": job.task, "method": job.method, "envs": job.envs, "seed": job.seed}
        theirs = {k: old.get(k) for k in mine}
        if theirs != mine:
            raise ValueError(f"{job.dir} holds another run ({theirs}), not {mine}; use another --out")
        tcfg = task_config(job.task, method=job.method, n_envs=job.envs, seed=job.seed, **_task_overrides(cfg))
        check_same_task(old, tcfg, f"{job.dir} holds another run")
    done = _existing_iterations(job.dir)
    if done > job.iterations:
        raise ValueError(f"{job.dir} is trained for {done} iterations, more than the {job.iterations} that "
                         f"--steps {job.steps} plans; pass the steps it was trained with or another --out")


def _training_job(cfg: ExperimentConfig, method: str, seed: int) -> RunJob:
    """The run of ``method`` and ``seed`` in a method comparison, at the plan's budget, in ``out/runs``."""
    exp = cfg.experiment
    return RunJob(f"{method}-s{seed}", exp.task, method, seed, cfg.steps or exp.default_steps, cfg.envs,
                  _ppo_for(cfg, method), cfg.out_dir / "runs" / f"{method}-s{seed}")


def _run_seeds(root: Path, method: str) -> list[int]:
    """Seeds of the ``<method>-s<seed>`` run folders under ``root``, ascending (none if it is missing)."""
    prefix = f"{method}-s"
    names = [d.name for d in root.iterdir() if d.is_dir()] if root.is_dir() else []
    return sorted(int(n[len(prefix):]) for n in names if n.startswith(prefix) and n[len(prefix):].isdigit())


def _earlier_finished_runs(p: Plan) -> tuple[list[RunJob], list[str]]:
    """Finished runs in ``p.out/runs`` of the experiment's other methods or seeds, and why others are left out.

    A comparison is often trained piecewise (``--methods e2e --seeds 1`` one day, ``--seeds 1,2`` the next);
    its table should show every run that the folder holds at the plan's budget, not just the ones named in
    the latest call. Runs under other settings (envs, task settings, steps) are named in the notes instead.
    """
    cfg, exp = p.config, p.config.experiment
    planned = {j.key for j in p.runs}
    found, skipped = [], []
    for m in exp.methods:
        for seed in _run_seeds(p.out / "runs", m):
            job = _training_job(cfg, m, seed)
            if job.key in planned:
                continue
            if not job.final_checkpoint.exists():
                if (job.dir / "config.json").exists():
                    skipped.append(f"{job.key} (unfinished: {_existing_iterations(job.dir)}/{job.iterations} iterations)")
                continue
            try:
                _check_run_dir(job, cfg)
            except ValueError as e:
                skipped.append(f"{job.key} ({e})")
                continue
            _ensure_run_summary(job)
            found.append(job)
    return found, skipped


def _reused_job(skill: str, path: str, k: int, cfg: ExperimentConfig) -> RunJob:
    from tsigl.rl.train import latest_checkpoint, ppo_from_dict

    d = Path(path)
    cfg_path = d / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"no trained run at {path!r} (config.json missing)")
    if latest_checkpoint(d) is None:
        raise FileNotFoundError(f"no model_*.pt checkpoint in {path!r}")
    rc = json.loads(cfg_path.read_text())
    task = DEPLOY_TASKS[skill][0]
    if rc.get("task") != task:
        raise ValueError(f"run {path!r} was trained on {rc.get('task')!r}, but {skill} needs {task!r}")
    ppo = ppo_from_dict(rc["ppo"])
    return RunJob(f"{skill}-{rc['method']}-reused{k}", task, rc["method"], int(rc.get("seed", 0)),
                  int(rc.get("steps_per_env", 0)), int(rc["envs"]), ppo, d, reused=True, skill=skill)


def plan(cfg: ExperimentConfig) -> Plan:
    """Everything ``cfg`` will run, validated before any work starts (methods, run folders, tasks)."""
    exp = cfg.experiment
    p = Plan(cfg)
    out = cfg.out_dir
    if exp.kind == "grasp":
        from tsigl.objects import resolve_objects

        p.objects = resolve_objects(cfg.objects)
        return p
    methods = cfg.methods or exp.methods
    have = _methods_available()
    missing = [m for m in methods if m not in have]
    if missing:
        raise ValueError(f"experiment {cfg.name!r} needs methods missing from tsigl.tasks.base.METHODS: "
                         f"{', '.join(missing)} (available: {', '.join(have)}); restrict with --methods")
    if exp.kind == "training":
        for m in methods:
            for s in cfg.seeds:
                p.runs.append(_training_job(cfg, m, s))
    else:
        skills = ("skill2", "skill3") if exp.kind == "deploy" else ("skill3",)
        by_skill: dict[str, list[RunJob]] = {}
        for skill in skills:
            task, budget = DEPLOY_TASKS[skill]
            reused = [path for s, path in cfg.runs if s == skill]
            if reused:
                jobs = [_reused_job(skill, path, k + 1, cfg) for k, path in enumerate(reused)]
            else:
                jobs = [RunJob(f"{skill}-tsigl-s{s}", task, "tsigl", s, cfg.steps or budget, cfg.envs,
                               _ppo_for(cfg, "tsigl"), out / "runs" / f"{skill}-tsigl-s{s}", skill=skill)
                        for s in cfg.seeds]
            by_skill[skill] = jobs
            p.runs.extend(jobs)
        if exp.kind == "deploy":
            for skill in skills:
                task = DEPLOY_TASKS[skill][0]
                p.evals.append({"skill": skill, "task": task, "policy": "ftodg", "run": None,
                                "file": out / "data" / "eval" / f"{skill}-ftodg.json"})
                # every gain at K_max: a policy with nothing learnt, the bar a learnt policy must clear
                p.evals.append({"skill": skill, "task": task, "policy": "ftodg", "run": None, "ftodg_action": 1.0,
                                "file": out / "data" / "eval" / f"{skill}-ftodg-kmax.json"})
                for job in by_skill[skill]:
                    p.evals.append({"skill": skill, "task": task, "policy": "trained", "run": job,
                                    "file": out / "data" / "eval" / f"{job.key}.json"})
        else:
            p.steps.append({"policy": "ftodg", "run": None, "file": out / "data" / "step" / "ftodg.json"})
            for job in by_skill["skill3"]:
                p.steps.append({"policy": "trained", "run": job, "file": out / "data" / "step" / f"{job.key}.json"})
    for job in p.runs:
        if not job.reused:
            _check_run_dir(job, cfg)
    return p


# ---- time estimate -------------------------------------------------------------------------------
def _measured_speed(run_dir: Path) -> float | None:
    """Median env-steps/s over the iterations a run's ``metrics.jsonl`` logged; None before the first."""
    rows = jsonio.read_jsonl(run_dir / "metrics.jsonl", missing_ok=True)
    sps = [r["steps_per_s"] for r in rows if r.get("steps_per_s")]
    return float(statistics.median(sps)) if sps else None


def _sibling_speed(job: RunJob) -> tuple[float, list[str]] | None:
    """Median env-steps/s logged by the other runs of ``job``'s task and method at its envs in the same
    folder (earlier seeds, finished or not), and their names; None if there are none. They ran on this
    machine at this experiment's settings, which predicts a new seed better than any fixed table."""
    found: dict[str, float] = {}
    for seed in _run_seeds(job.dir.parent, job.method):
        d = job.dir.parent / f"{job.method}-s{seed}"
        if d == job.dir:
            continue
        try:
            c = json.loads((d / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if (c.get("task"), c.get("method"), c.get("envs")) != (job.task, job.method, job.envs):
            continue
        try:
            sps = _measured_speed(d)
        except ValueError:  # its last line is being written by a training beside this call
            continue
        if sps is not None:
            found[d.name] = sps
    return (float(statistics.median(found.values())), list(found)) if found else None


def calibrate(p: Plan, log: Log = print) -> dict[str, float]:
    """Env-steps/s per task from a 2-iteration training run at the plan's envs (the 2nd iteration's speed)."""
    from tsigl.rl.train import train

    speeds = {}
    for task in sorted({j.task for j in p.runs if not j.reused}):
        job = next(j for j in p.runs if j.task == task)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.time()
            train(task, "tsigl", envs=job.envs, steps=2 * job.ppo.num_steps_per_env, seed=0, out=tmp,
                  ppo=job.ppo, progress=False, **_task_overrides(p.config))
            rows = jsonio.read_jsonl(Path(tmp) / "metrics.jsonl", missing_ok=True)
        speeds[task] = float(rows[-1]["steps_per_s"])
        log(f"calibration: {task} {speeds[task]:.0f} env-steps/s at {job.envs} envs ({time.time() - t0:.0f} s)")
    return speeds


def estimate(p: Plan, calibrated: dict[str, float] | None = None) -> dict[str, Any]:
    """Expected wall-clock seconds of what is left to do in ``p``, with the source of every speed."""
    cfg = p.config
    out: dict[str, Any] = {"train_s": 0.0, "eval_s": 0.0, "grasp_s": 0.0, "sources": {}, "runs_left": 0}
    if p.objects:
        from tsigl.experiments.grasp_test import GraspTestConfig

        g = cfg.grasp or GraspTestConfig()
        sim_s = 2 * g.settle + (g.ramp_max_n - g.ramp_start_n) / g.ramp_rate + g.pulse_end + g.return_after
        cached = sum(_grasp_cached(p, o, g) for o in p.objects)
        out["grasp_s"] = (len(p.objects) - cached) * sim_s * GRASP_WALL_PER_SIM_S
        out["sources"]["grasp"] = (f"{GRASP_WALL_PER_SIM_S} wall s per simulated s, measured on the cuboid (upper "
                                   f"bound: the ramp stops early once every direction slipped)")
    for job in p.runs:
        if job.reused:
            continue
        left = job.iterations - min(_existing_iterations(job.dir), job.iterations)
        if left == 0:
            continue
        out["runs_left"] += 1
        f = METHOD_SPEED_FACTOR.get(job.method, 1.0)
        by = f" x {f} for {job.method}" if f != 1 else ""
        sps, src = _measured_speed(job.dir), "median of this run's logged iterations"
        sib = _sibling_speed(job) if sps is None else None
        if sib is not None:
            sps, src = sib[0], f"median logged by {', '.join(sib[1])} in this folder"
        if sps is None and calibrated and job.task in calibrated:
            sps, src = calibrated[job.task] * f, f"TSIGL calibration just now{by}"
        if sps is None:
            sps = SPEED_TABLE.get(job.task, SPEED_TABLE["skill2-reposition"])["train"] * f
            src = f"SPEED_TABLE, measured here at load 2-3{by}"
        out["train_s"] += left * job.ppo.num_steps_per_env * job.envs / sps
        out["sources"][job.key] = f"{sps:.0f} env-steps/s ({src})"
    from tsigl.tasks.registry import task_config

    envs = cfg.eval_envs or cfg.envs
    for ev in p.evals:
        if _eval_cached(ev, cfg):
            continue
        tc = task_config(ev["task"])
        cap = cfg.eval_max_steps or tc.goal_steps * tc.max_successes + 10
        n_obj = len(paper.DEPLOY_OBJECTS)
        rate = SPEED_TABLE[ev["task"]]["eval"]
        if calibrated and ev["task"] in calibrated:  # collection runs faster than training by the table's ratio
            rate = calibrated[ev["task"]] * rate / SPEED_TABLE[ev["task"]]["train"]
        out["eval_s"] += n_obj * envs * cap / rate
        out["sources"]["evaluation"] = ("SPEED_TABLE collection speed; upper bound: every object runs until its "
                                        "slowest env resets (at most 50 goals x T)")
    for st in p.steps:
        if not _step_cached(st, cfg):
            out["eval_s"] += cfg.step_envs * cfg.step_time / 0.05 / SPEED_TABLE["skill3-reorient"]["eval"] + 5
    out["total_s"] = out["train_s"] + out["eval_s"] + out["grasp_s"]
    return out


def _hms(s: float) -> str:
    s = max(0.0, float(s))
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def describe(p: Plan, est: dict[str, Any]) -> str:
    """The plan and its expected wall time, as printed before an experiment starts."""
    cfg = p.config
    lines = [f"experiment {cfg.name} -> {cfg.out_dir}", f"  command: {cfg.command()}"]
    if p.objects:
        lines.append(f"  Skill 1 on {len(p.objects)} objects: {', '.join(p.objects)}")
    new = [j for j in p.runs if not j.reused]
    if new:
        j0 = new[0]
        done = sum(1 for j in new if _existing_iterations(j.dir) >= j.iterations)
        lines.append(f"  {len(new)} training runs ({done} finished), {j0.envs} envs x {j0.steps} steps/env "
                     f"({j0.iterations} iterations, {j0.iterations * j0.ppo.num_steps_per_env * j0.envs:,} env steps) "
                     f"each: {', '.join(j.key for j in new)}")
    for j in p.runs:
        if j.reused:
            lines.append(f"  reusing {j.dir} ({j.task}, {j.method}, seed {j.seed})")
    if p.evals:
        lines.append(f"  {len(p.evals)} evaluations x {len(paper.DEPLOY_OBJECTS)} objects, "
                     f"{cfg.eval_envs or cfg.envs} envs each")
    if p.steps:
        lines.append(f"  {len(p.steps)} step responses ({cfg.step_envs} envs, {cfg.step_angle} rad)")
    parts = [f"{k} {_hms(est[k + '_s'])}" for k in ("grasp", "train", "eval") if est[k + "_s"] > 0]
    lines.append(f"  expected wall time on this machine: ~{_hms(est['total_s'])}"
                 + (f" ({', '.join(parts)})" if parts else " (everything is done already)"))
    for k, v in est["sources"].items():
        lines.append(f"    speed {k}: {v}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines.append(f"    (current load average {load:.1f} on {os.cpu_count()} cores; not included: building the initial "
                 f"grasps of an object on first use, minutes per object, then cached)")
    return "\n".join(lines)


# ---- helpers -------------------------------------------------------------------------------------
def _jsonable(x: Any) -> Any:
    """Plain JSON values (numpy arrays as lists), non-finite numbers as None: what a results file holds."""
    return jsonio.finite(json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))))


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # per process: two calls may share a folder
    tmp.write_text(json.dumps(_jsonable(obj), indent=2, allow_nan=False))  # _jsonable made it finite
    tmp.replace(path)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def _task_overrides(cfg: ExperimentConfig, objects: bool = True) -> dict[str, Any]:
    """TaskConfig overrides of every task the experiment builds (``objects=False``: without "objects")."""
    out = dict(cfg.task_overrides)
    if cfg.threads:
        out["threads"] = cfg.threads
    if not objects:
        out.pop("objects", None)
    return out


def _fmt(x: Any, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return f"{x:.{nd}f}"


def _mean_std(xs: list[float], nd: int = 1) -> str:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return "—"
    if len(xs) == 1:
        return _fmt(float(xs[0]), nd)
    return f"{np.mean(xs):.{nd}f} ± {np.std(xs):.{nd}f}"


SIMD_FLAGS: tuple[str, ...] = ("avx512f", "avx2", "fma", "neon", "asimd")
"""CPU features whose presence changes which code paths numpy, MuJoCo and torch take, and so the rounding."""


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name and its vector extensions among :data:`SIMD_FLAGS`, from ``/proc/cpuinfo``
    (or the text given); the platform's processor string where that file is missing."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return platform.processor() or "unknown"
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, val = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), val.strip())  # the first core's entry stands for all
    name = fields.get("model name") or fields.get("Model") or fields.get("CPU part") or platform.processor()
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    simd = [f for f in SIMD_FLAGS if f in flags]
    return f"{name or 'unknown'} ({' '.join(simd) or 'no listed SIMD'})"


def versions() -> dict[str, str]:
    """What shapes the numbers, besides the code: python, the machine's CPU, tsigl and its libraries."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform(), "cpus": str(os.cpu_count()),
           "cpu": cpu_model()}
    for pkg in ("tsigl", "numpy", "mujoco", "torch", "rsl-rl-lib", "gymnasium-robotics", "daqp", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


# ---- training ------------------------------------------------------------------------------------
def _run_summary(job: RunJob) -> dict[str, Any]:
    rows = jsonio.read_jsonl(job.dir / "metrics.jsonl", missing_ok=True)
    if not rows:
        raise FileNotFoundError(f"{job.dir}/metrics.jsonl has no rows")
    last = rows[-1]
    emas = [r["consecutive_successes_ema"] for r in rows if r.get("consecutive_successes_ema") is not None]
    return {"key": job.key, "task": job.task, "method": job.method, "seed": job.seed, "envs": job.envs,
            "steps_per_env": last["steps_per_env"], "env_steps": last["env_steps"], "iterations": len(rows),
            "consecutive_successes_ema": last["consecutive_successes_ema"], "max_ema": max(emas) if emas else None,
            "drops_total": last["drops_total"], "steps_per_s_median": _measured_speed(job.dir), "reused": job.reused,
            "dir": str(job.dir)}


def _ensure_run_summary(job: RunJob) -> None:
    """Write a finished run's run_summary.json if an earlier call did not (a run trained outside the experiment)."""
    if not (job.dir / "run_summary.json").exists():
        _write_json(job.dir / "run_summary.json", {**_run_summary(job), "finished": True})


def _train_job(job: RunJob, cfg: ExperimentConfig, log: Log) -> bool:
    """Train (or resume) ``job`` unless finished. Returns whether training ran."""
    from tsigl.rl.train import train

    summary_path = job.dir / "run_summary.json"
    if job.reused or job.final_checkpoint.exists():
        if not job.reused:
            _ensure_run_summary(job)
        return False
    done = _existing_iterations(job.dir)
    log(f"{'resuming' if done else 'training'} {job.key}: {job.task}/{job.method} seed {job.seed}, "
        f"iteration {done}/{job.iterations}")
    t0 = time.time()
    train(task=job.task, method=job.method, envs=job.envs, steps=job.steps, seed=job.seed, out=job.dir,
          resume=True, ppo=job.ppo, progress=cfg.progress, **_task_overrides(cfg))
    if not job.final_checkpoint.exists():
        raise RuntimeError(f"training {job.key} ended without its final checkpoint {job.final_checkpoint}")
    _write_json(summary_path, {**_run_summary(job), "finished": True, "wall_s_last_session": time.time() - t0})
    return True


def _curves(jobs: list[RunJob], data: Path, metrics: dict[str, list[dict]] | None = None) -> dict[str, dict[str, Any]]:
    """Per method: EMA and cumulative drops, mean and min-max over seeds; writes data/runs/*.csv, curves.csv.
    ``metrics``: each job's metric lines, by key, where the caller has read them already."""
    by_method: dict[str, list[list[dict]]] = {}
    for job in jobs:
        rows = metrics[job.key] if metrics is not None else jsonio.read_jsonl(job.dir / "metrics.jsonl", missing_ok=True)
        _write_csv(data / "runs" / f"{job.key}.csv", rows)
        by_method.setdefault(job.method, []).append(rows)
    curves, flat = {}, []
    for m, runs in by_method.items():
        n = min(len(r) for r in runs)
        steps = [runs[0][i]["steps_per_env"] for i in range(n)]
        ema = np.array([[r[i]["consecutive_successes_ema"] or 0.0 for i in range(n)] for r in runs])
        drops = np.array([[r[i]["drops_total"] for i in range(n)] for r in runs], dtype=float)
        c = {"steps": steps, "env_steps": [runs[0][i]["env_steps"] for i in range(n)], "n": len(runs),
             "ema_mean": ema.mean(0).tolist(), "ema_std": ema.std(0).tolist(), "ema_lo": ema.min(0).tolist(),
             "ema_hi": ema.max(0).tolist(), "drops_mean": drops.mean(0).tolist(), "drops_std": drops.std(0).tolist(),
             "drops_lo": drops.min(0).tolist(), "drops_hi": drops.max(0).tolist()}
        curves[m] = c
        for i in range(n):
            flat.append({"method": m, **{k: (v[i] if isinstance(v, list) else v) for k, v in c.items()}})
    _write_csv(data / "curves.csv", flat)
    return curves


def _at_step(job_rows: list[dict], step: int | None) -> float | None:
    if step is None:
        return None
    for r in job_rows:
        if r["steps_per_env"] >= step:
            return r["consecutive_successes_ema"]
    return None


WINDOW = 50
"""Iterations averaged in the "last 50 iterations" figures: the EMA moves only at episode ends, so one
iteration's value (the final one, say) swings by several successes from one iteration to the next."""


def _window_mean(job_rows: list[dict], n: int = WINDOW) -> float | None:
    """Mean success EMA over the last ``n`` of ``job_rows`` (metric lines of one run); None if none."""
    vals = [r["consecutive_successes_ema"] for r in job_rows[-n:] if r.get("consecutive_successes_ema") is not None]
    return float(np.mean(vals)) if vals else None


def _curve_table(jobs: list[RunJob], metrics: dict[str, list[dict]], title: str, parts: int = 5) -> dict:
    """Per run, the mean EMA over the last :data:`WINDOW` iterations and the drops so far, at the end of
    each ``1/parts`` of its iterations: the learning curve as numbers, for text that quotes it.
    ``metrics``: each job's metric lines, by key."""
    def end_row(j: RunJob, k: int) -> int:  # index of the iteration that ends part k of j's budget
        return math.ceil(j.iterations * k / parts) - 1

    ref = jobs[0]
    cols = [f"{k}/{parts}: {(end_row(ref, k) + 1) * ref.ppo.num_steps_per_env} steps" for k in range(1, parts + 1)]
    rows = []
    for j in jobs:
        jr = metrics[j.key]
        cells = []
        for k in range(1, parts + 1):
            i = end_row(j, k)
            cells.append("—" if i >= len(jr) else f"{_window_mean(jr[:i + 1]):.1f} / {jr[i]['drops_total']}")
        rows.append([METHOD_LABELS.get(j.method, j.method), str(j.seed), *cells])
    return {"title": f"{title}: learning curve", "columns": ["method", "seed", *cols], "rows": rows,
            "notes": [f"Each cell: success EMA averaged over the {WINDOW} iterations ending at that point of the "
                      "budget (steps per env), / drops in training so far."]}


def _join_sources(*numbers: paper.PaperNumber | None) -> str:
    """The paper sources of ``numbers``, each part named once: the successes and drops of a method often
    come from the same section and figure ("§4.2.3 TSIGL bullet; Fig. 7(b)" and "…; Fig. 7(b) table")."""
    parts = [part.strip() for x in numbers if x for part in x.source.split(";")]
    return "; ".join(dict.fromkeys(p for p in parts if p)) or "—"


def _training_table(exp_name: str, jobs: list[RunJob], metrics: dict[str, list[dict]],
                    title: str) -> tuple[dict, list[dict], dict]:
    """The ours-vs-paper table of a method comparison, its headline rows and the machine-readable results.
    ``metrics``: each job's metric lines, by key."""
    cols = ["method", "seeds", "steps/env", "success EMA, final", f"success EMA, last {WINDOW} iterations",
            "success EMA, best", "at the paper's step", "drops in training", "paper: successes", "paper: drops",
            "paper source"]
    rows, head, results = [], [], {}
    methods = list(dict.fromkeys(j.method for j in jobs))
    for m in methods:
        mj = [j for j in jobs if j.method == m]
        sums = [json.loads((j.dir / "run_summary.json").read_text()) for j in mj]
        rows_by = [metrics[j.key] for j in mj]
        p_succ, p_drop = paper.training_numbers(exp_name, m)
        at = p_succ.at_steps if p_succ else None
        at_vals = [_at_step(r, at) for r in rows_by]
        if at is None:
            at_cell = "—"
        elif any(v is None for v in at_vals):
            at_cell = f"not reached ({at} steps)"
        else:
            at_cell = f"{_mean_std(at_vals)} at {at}"
        final = [s["consecutive_successes_ema"] for s in sums]
        last = [_window_mean(r) for r in rows_by]
        drops = [s["drops_total"] for s in sums]
        rows.append([METHOD_LABELS.get(m, m), ",".join(str(j.seed) for j in mj), str(sums[0]["steps_per_env"]),
                     _mean_std(final, 2), _mean_std(last, 2), _mean_std([s["max_ema"] for s in sums], 2), at_cell,
                     f"{np.mean(drops):.0f} ({', '.join(str(d) for d in drops)})",
                     p_succ.cell() if p_succ else "—", p_drop.cell() if p_drop else "—",
                     _join_sources(p_succ, p_drop)])
        results[m] = {"final_ema_mean": float(np.mean(final)), "final_ema_per_seed": final,
                      f"last{WINDOW}_ema_per_seed": last,
                      "best_ema_per_seed": [s["max_ema"] for s in sums], "drops_per_seed": drops,
                      "drops_mean": float(np.mean(drops)), "steps_per_env": sums[0]["steps_per_env"],
                      "envs": sums[0]["envs"], "seeds": [j.seed for j in mj],
                      "paper_successes": p_succ.value if p_succ else None,
                      "paper_drops": p_drop.value if p_drop else None}
        head.append({"what": f"{METHOD_LABELS.get(m, m)}: success EMA (final) / drops",
                     "ours": f"{_mean_std(final, 2)} / {np.mean(drops):.0f}",
                     "paper": f"{p_succ.cell() if p_succ else '—'} / {p_drop.cell() if p_drop else '—'}",
                     "source": _join_sources(p_succ, p_drop)})
    table = {"title": title, "columns": cols, "rows": rows,
             "notes": ["Success EMA: consecutive successes at episode resets, exponential moving average (factor "
                       "0.1), mean ± std over seeds; drops: cumulative during training, mean (per seed).",
                       "The paper trains 96 envs; drop counts scale with envs x steps."]}
    return table, head, results


def _budget_notes(jobs: list[RunJob], default_steps: dict[str, int]) -> list[str]:
    notes = []
    for task, budget in default_steps.items():
        tj = [j for j in jobs if j.task == task and not j.reused]
        if tj and (tj[0].steps < budget or tj[0].envs != 96):
            notes.append(f"Budget below the paper's on {task}: {tj[0].envs} envs x {tj[0].steps} steps/env "
                         f"(paper: 96 envs x ~{budget} steps); compare the numbers with that in mind.")
    return notes


# ---- evaluation and step response ----------------------------------------------------------------
def _eval_settings(ev: dict[str, Any], cfg: ExperimentConfig) -> dict[str, Any]:
    from tsigl.rl.train import latest_checkpoint, policy_digest

    run = ev["run"]
    ck = latest_checkpoint(run.dir) if run is not None and run.dir.exists() else None
    # the policy's weights, not the file's mtime: a clone, a copy or an archived (policy-only) checkpoint
    # of the same policy keeps its evaluations valid, and a retrained one does not
    return {"task": ev["task"], "policy": ev["policy"], "run": None if run is None else str(run.dir),
            "checkpoint": None if ck is None else ck.name, "policy_sha256": None if ck is None else policy_digest(ck),
            "objects": list(paper.DEPLOY_OBJECTS), "envs": cfg.eval_envs or cfg.envs,
            "max_steps": cfg.eval_max_steps, "seed": cfg.eval_seed, "task_overrides": _task_overrides(cfg, objects=False),
            # only where it is not the default, so the files of mid-gain evaluations made before stay valid
            **({} if (a := _other_ftodg_action(ev)) is None else {"ftodg_action": a})}


def _other_ftodg_action(ev: dict[str, Any]) -> float | None:
    """The fixed action of an "ftodg" evaluation where it is not the mid-gain baseline's; None for that."""
    from tsigl.tasks.base import FTODG_BASELINE_ACTION

    a = ev.get("ftodg_action", FTODG_BASELINE_ACTION)
    return None if a == FTODG_BASELINE_ACTION else a


def _eval_label(ev: dict[str, Any]) -> str:
    """"ftodg", "ftodg-kmax" or the trained run's key."""
    if ev["run"] is not None:
        return ev["run"].key
    return "ftodg" if _other_ftodg_action(ev) is None else "ftodg-kmax"


def _eval_cached(ev: dict[str, Any], cfg: ExperimentConfig) -> bool:
    f = ev["file"]
    return f.exists() and json.loads(f.read_text()).get("settings") == _jsonable(_eval_settings(ev, cfg))


def _run_eval(ev: dict[str, Any], cfg: ExperimentConfig) -> bool:
    from tsigl.rl.evaluate import evaluate

    if _eval_cached(ev, cfg):
        return False
    s = _eval_settings(ev, cfg)
    t0 = time.time()
    res = evaluate(s["run"], policy=ev["policy"], task=ev["task"], objects=tuple(s["objects"]), envs=s["envs"],
                   seed=s["seed"], max_steps=s["max_steps"], progress=cfg.progress,
                   **({"ftodg_action": s["ftodg_action"]} if "ftodg_action" in s else {}),
                   **_task_overrides(cfg, objects=False))
    _write_json(ev["file"], {"settings": s, "result": res, "wall_s": time.time() - t0})
    return True


def _step_settings(st: dict[str, Any], cfg: ExperimentConfig) -> dict[str, Any]:
    s = _eval_settings({"task": "skill3-reorient", "policy": st["policy"], "run": st["run"]}, cfg)
    s.update(objects=["tuna_can"], envs=cfg.step_envs, axis=list(cfg.step_axis), angle=cfg.step_angle,
             time=cfg.step_time, max_steps=None)
    return s


def _step_cached(st: dict[str, Any], cfg: ExperimentConfig) -> bool:
    f = st["file"]
    return f.exists() and json.loads(f.read_text()).get("settings") == _jsonable(_step_settings(st, cfg))


def step_response(run_dir: str | Path | None, policy: str, cfg: ExperimentConfig) -> dict[str, Any]:
    """Orientation error (rad) of every env after one fixed goal step R_d = Rot(axis, angle) R_obj(0).

    The goal is re-applied, unchanged, whenever the task would draw a new one (a success), so the
    error follows one step for ``cfg.step_time`` seconds. Values after a drop are NaN.
    """
    import torch

    from tsigl.rl.vecenv import TsiglVecEnv
    from tsigl.tasks.base import FTODG_BASELINE_ACTION, Task, rotation_angle
    from tsigl.tasks.registry import task_config

    R_step = axis_angle_to_mat(np.array(cfg.step_axis), cfg.step_angle)

    class FixedGoalTask(Task):
        """The skill-3 task with one fixed goal rotation relative to the object's pose at reset."""

        def _sample_goals(self, idx: np.ndarray) -> None:
            self.R_d[idx] = R_step @ self.anchor_rot[idx]
            self.x_d[idx] = self.anchor_pos[idx]

    method = "tsigl"
    if run_dir is not None:
        method = json.loads((Path(run_dir) / "config.json").read_text())["method"]
    tcfg = task_config("skill3-reorient", method=method, n_envs=cfg.step_envs, seed=cfg.eval_seed,
                       objects=("tuna_can",), goal_time=cfg.step_time, **_task_overrides(cfg, objects=False))
    env = TsiglVecEnv(FixedGoalTask(tcfg))
    try:
        pol = None
        if policy == "trained":
            from tsigl.rl.train import load_policy

            pol = load_policy(run_dir, env)
        task = env.task
        r = task.sim.readout(task.fingers)
        errs = [rotation_angle(task.R_d, r.obj_rot)]
        alive = np.ones(task.n, dtype=bool)
        obs = env.get_observations()
        for _ in range(tcfg.goal_steps - 1):  # the last step would time the goal out and reset
            with torch.inference_mode():
                a = torch.full((task.n, env.num_actions), FTODG_BASELINE_ACTION) if pol is None else pol(obs)
            obs, _, dones, extras = env.step(a)
            # a termination before the goal's time-out is a drop (50 successes cannot happen in one T); the
            # env has been reset inside step, so its later values belong to a new episode
            alive &= ~(dones.numpy().astype(bool) & ~extras["time_outs"].numpy().astype(bool))
            e = rotation_angle(task.R_d, task.controller.hand_state().obj_rot)
            errs.append(np.where(alive, e, np.nan))
    finally:
        env.close()
    E = np.array(errs)  # (T, N)
    t = np.arange(len(E)) * tcfg.control_dt
    return {"t": t.tolist(), "error": E.T.tolist(), "delta": tcfg.delta, "dropped": int((~alive).sum()),
            "method": method}


def _run_step(st: dict[str, Any], cfg: ExperimentConfig) -> bool:
    if _step_cached(st, cfg):
        return False
    s = _step_settings(st, cfg)
    t0 = time.time()
    res = step_response(s["run"], st["policy"], cfg)
    _write_json(st["file"], {"settings": s, "result": res, "wall_s": time.time() - t0})
    return True


# ---- Skill 1 -------------------------------------------------------------------------------------
def _grasp_file(p: Plan, obj: str) -> Path:
    return p.out / "data" / "grasp" / f"{obj}.json"


def _grasp_cached(p: Plan, obj: str, g) -> bool:
    f = _grasp_file(p, obj)
    return f.exists() and json.loads(f.read_text()).get("config") == _jsonable(dataclasses.asdict(g))


def _do_grasp(p: Plan, bar) -> tuple[list[dict], dict]:
    from tsigl.experiments import grasp_test
    from tsigl.viz.plots import plot_pulse_grid, plot_slip_forces

    g = p.config.grasp or grasp_test.GraspTestConfig()
    res = {}
    for obj in p.objects:
        if bar is not None:
            bar.set_description(f"grasp-force: {obj}")
        if not _grasp_cached(p, obj, g):
            t0 = time.time()
            r = grasp_test.run([obj], g)[obj]
            _write_json(_grasp_file(p, obj), {"config": dataclasses.asdict(g), "result": r, "wall_s": time.time() - t0})
        res[obj] = json.loads(_grasp_file(p, obj).read_text())["result"]
        if bar is not None:
            bar.update(1)
    out = p.out
    csv_rows = []
    for obj, r in res.items():
        for d, f in r["slip_force_by_direction_n"].items():
            csv_rows.append({"object": obj, "direction": d, "slip_force_n": f,
                             "held_to_ramp_max": f is None, "pulse_peak_mm": r["peak_by_direction_mm"][d],
                             "pulse_return_error_mm": r["return_error_by_direction_mm"][d],
                             "dropped_in_pulse": d in r["dropped_in_pulse"]})
    _write_csv(out / "data" / "grasp_force.csv", csv_rows)
    plot_slip_forces(res, out / "slip_force.png", paper_n=paper.GRASP_MAX_FORCE.value, ramp_max_n=g.ramp_max_n)
    plot_pulse_grid(res, g, out / "pulse.png")
    rows = []
    for obj, r in res.items():
        ret = r["return_error_mm"]
        rows.append([obj, _fmt(r["max_force_n"], 2), _fmt(r["max_force_best_direction_n"], 2)
                     + (" (held to ramp end)" if r["held_to_ramp_max"] else ""), paper.GRASP_MAX_FORCE.cell(),
                     _fmt(r["peak_displacement_mm"], 2),
                     _fmt(ret, 2) if ret is not None else f"dropped in {', '.join(r['dropped_in_pulse'])}",
                     paper.GRASP_PULSE.cell() if obj == "cuboid" else "—"])
    table = {"title": "Skill 1: external force the grasp withstands, and the 4.6 N pulse",
             "columns": ["object", "slip force, worst direction (N)", "slip force, best direction (N)",
                         "paper", f"{g.pulse_n} N pulse: peak displacement (mm)",
                         f"return error {g.return_after} s after (mm)", "paper (pulse)"],
             "rows": rows,
             "notes": [f"Ramp from {g.ramp_start_n} N at {g.ramp_rate} N/s up to {g.ramp_max_n} N along ±x, ±y, ±z; "
                       f"slip = more than {g.slip_mm} mm relative to the tip centroid. f_d = {g.f_d} N/m, "
                       f"C = {g.damping}, joint springs {g.joint_stiffness} N·m/rad, weight feed-forward "
                       f"{'on (our addition)' if g.weight_feedforward else 'off'}.",
                       f"Paper: {paper.GRASP_MAX_FORCE.source}; {paper.GRASP_PULSE.source}."]}
    head = [{"what": f"Skill 1 slip force (worst direction), {obj}", "ours": f"{_fmt(r['max_force_n'], 2)} N",
             "paper": paper.GRASP_MAX_FORCE.cell(), "source": paper.GRASP_MAX_FORCE.source} for obj, r in res.items()]
    summary = {"tables": [table], "headline": head,
               "figures": [{"file": "slip_force.png", "caption": "Slip force per object (paper Fig. 4(a))."},
                           {"file": "pulse.png", "caption": f"Displacement under the {g.pulse_n} N pulse "
                                                            f"(paper Fig. 4(b), the cuboid)."}],
               "data": ["data/grasp_force.csv"] + [f"data/grasp/{o}.json" for o in res],
               "results": {o: {k: v for k, v in r.items() if k != "trace"} for o, r in res.items()},
               "paper": {"max_force": dataclasses.asdict(paper.GRASP_MAX_FORCE),
                         "pulse": dataclasses.asdict(paper.GRASP_PULSE)}}
    return csv_rows, summary


# ---- the experiment ------------------------------------------------------------------------------
def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return contextlib.nullcontext(None)
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="job", dynamic_ncols=True, position=0, leave=True)


def _update_meta(out: Path, change: Callable[[dict[str, Any]], dict[str, Any]]) -> dict[str, Any]:
    """Write ``out/meta.json`` as ``change`` makes it from the file's content now ({} if none); return it.

    Two calls may share a folder, one per core: the read and the write happen under an exclusive lock on
    ``out/.meta.lock`` (where the platform has ``fcntl``), so neither overwrites what the other wrote between.
    """
    meta_path = out / "meta.json"
    with open(out / ".meta.lock", "a") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        meta = change(json.loads(meta_path.read_text()) if meta_path.exists() else {})
        _write_json(meta_path, meta)
    return meta


def finish_meta(out: Path, meta: dict[str, Any], session: dict[str, Any]) -> dict[str, Any]:
    """Write ``out/meta.json`` at the end of a call: ``meta`` marked done, with ``session`` (this call's) closed.

    Each side-by-side call read meta.json when it started, so writing back its own copy would drop the
    sessions another added since: the sessions are taken from the file as it is now, this call's entry
    replaced in place. The folder's command and status become this call's, since its summary.json and
    table.md are the ones now on disk.
    """
    def closed(now: dict[str, Any]) -> dict[str, Any]:
        sessions = list(now.get("sessions", meta["sessions"]))
        mine = [i for i, s in enumerate(sessions)
                if s.get("start") == session["start"] and s.get("command") == session["command"]]
        if mine:
            sessions[mine[-1]] = session
        else:
            sessions.append(session)
        return {**meta, "start": now.get("start", meta["start"]), "sessions": sessions, "status": "done",
                "end": session["end"], "wall_s": round(sum(s.get("wall_s", 0) for s in sessions), 1)}

    return _update_meta(out, closed)


def run_experiment(cfg: ExperimentConfig, argv: list[str] | None = None, log: Log = print,
                   execute: Callable[[Plan, Log, Callable[[str], None]], tuple[list[str], list[str]]] | None = None,
                   ) -> dict[str, Any]:
    """Plan, estimate, print, run (skipping what is finished) and write the experiment folder.

    Returns the summary plus ``trained`` / ``skipped`` (run keys) and ``wall_s`` of this call.
    ``execute(plan, log, done)``, if given, runs the plan's training runs, evaluations and step responses
    instead of this process (calling ``done(name)`` as each ends) and returns (trained, skipped) run keys:
    :class:`tsigl.experiments.cluster.RayExecutor` runs them on a Ray cluster.
    """
    p = plan(cfg)  # validates everything before any work
    # load what writes the tables now, not hours later when the runs end: a package updated in between
    # would give a new plot module on top of old modules loaded at the start, which may not fit it
    import tsigl.viz.plots  # noqa: F401
    out = p.out
    out.mkdir(parents=True, exist_ok=True)
    calibrated = calibrate(p, log) if cfg.calibrate and any(not j.reused for j in p.runs) else None
    est = estimate(p, calibrated)
    log(describe(p, est))
    start, t0 = _now(), time.time()
    # each call keeps its own versions: a folder trained over several sittings may span machines, and runs
    # repeat bit for bit only on the same CPU and libraries
    session = {"start": start, "command": cfg.command(), "argv": argv, "estimate_s": round(est["total_s"], 1),
               "versions": versions()}

    def started(old: dict[str, Any]) -> dict[str, Any]:
        if old and old.get("experiment") != cfg.name:
            raise ValueError(f"{out} holds experiment {old.get('experiment')!r}, not {cfg.name!r}; use another --out")
        return {"experiment": cfg.name, "title": cfg.experiment.title, "command": cfg.command(), "argv": argv,
                "api_overrides": cfg.api_overrides(), "status": "running", "start": old.get("start", start),
                "versions": session["versions"], "estimate": est, "sessions": old.get("sessions", []) + [session]}

    meta = _update_meta(out, started)

    trained, skipped = [], []
    n_jobs = len(p.objects) + len(p.runs) + len(p.evals) + len(p.steps)
    with _progress(n_jobs, cfg.name, cfg.progress) as bar:
        def say(msg: str) -> None:  # keep the progress bar intact around log lines
            if bar is not None:
                bar.clear()
            log(msg)
            if bar is not None:
                bar.refresh()

        def step_done(desc: str) -> None:
            if bar is not None:
                bar.set_description(f"{cfg.name}: {desc}")
                bar.update(1)

        summary: dict[str, Any]
        if p.objects:
            _, summary = _do_grasp(p, bar)
        if execute is not None:  # elsewhere (a cluster), as its tasks end
            trained, skipped = execute(p, say, step_done)
        else:
            for job in p.runs:
                if bar is not None:
                    bar.set_description(f"{cfg.name}: {job.key}")
                (trained if _train_job(job, cfg, say) else skipped).append(job.key)
                step_done(job.key)
            for ev in p.evals:
                _run_eval(ev, cfg)
                step_done(f"eval {ev['skill']} {_eval_label(ev)}")
            for st in p.steps:
                _run_step(st, cfg)
                step_done(f"step {st['run'].key if st['run'] else 'ftodg'}")

    kind = cfg.experiment.kind
    if kind == "training":
        summary = _summarize_training(p)
    elif kind == "deploy":
        summary = _summarize_deploy(p)
    elif kind == "step":
        summary = _summarize_step(p)
    exp = cfg.experiment
    # a training table also holds runs that earlier calls finished: name the command that gives all of them
    command = summary.pop("command", None) or cfg.command()
    summary = {"experiment": cfg.name, "title": exp.title, "description": exp.description,
               "paper_figure": exp.paper_figure, "command": command, **summary}
    summary.setdefault("notes", [])
    _write_json(out / "summary.json", summary)
    (out / "table.md").write_text(markdown_tables(summary))
    end = _now()
    session.update(end=end, wall_s=round(time.time() - t0, 1), trained=trained, skipped=skipped)
    meta = finish_meta(out, meta, session)
    log(f"done in {_hms(session['wall_s'])}: {out}/table.md, summary.json, {len(summary['figures'])} figures")
    return {**summary, "trained": trained, "skipped": skipped, "wall_s": session["wall_s"]}


def _summarize_training(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_training_comparison

    cfg, exp = p.config, p.config.experiment
    earlier, left_out = _earlier_finished_runs(p)
    order = {m: i for i, m in enumerate(exp.methods)}
    jobs = sorted(p.runs + earlier, key=lambda j: (order.get(j.method, len(order)), j.seed))
    # read once for figure and tables
    metrics = {j.key: jsonio.read_jsonl(j.dir / "metrics.jsonl", missing_ok=True) for j in jobs}
    curves = _curves(jobs, p.out / "data", metrics)
    marks = {}
    for m in curves:
        succ, _ = paper.training_numbers(cfg.name, m)
        pts = [(succ.at_steps, succ.value)] if succ and succ.value is not None and succ.at_steps else []
        if cfg.name == "ablation-skill2" and m == "tsigl":
            pts.append((paper.ABLATION_SKILL2_TSIGL_8K.at_steps, paper.ABLATION_SKILL2_TSIGL_8K.value))
        if pts:
            marks[m] = pts
    labels = {}
    for m in curves:
        succ, drop = paper.training_numbers(cfg.name, m)
        labels[m] = METHOD_LABELS.get(m, m) + (f" [paper: {'diverges' if succ.value is None else f'{succ.value:g}'}, "
                                               f"{drop.value:g} drops]" if succ and drop else "")
    plot_training_comparison(curves, p.out / "learning_curves.png", labels=labels, title=f"{exp.title} ({exp.task})",
                             envs=cfg.envs, paper_marks=marks)
    table, head, results = _training_table(cfg.name, jobs, metrics, f"{exp.title}: {exp.task}")
    curve = _curve_table(jobs, metrics, f"{exp.title}: {exp.task}")
    notes = _budget_notes(jobs, {exp.task: exp.default_steps})
    if earlier:
        notes.append(f"Also in this table, finished by earlier calls in this folder (meta.json lists their commands): "
                     f"{', '.join(j.key for j in earlier)}.")
    if left_out:
        notes.append(f"Not in this table: {'; '.join(left_out)}.")
    return {"command": _table_command(cfg, jobs), "tables": [table, curve], "headline": head, "results": results,
            "figures": [{"file": "learning_curves.png",
                         "caption": f"Success EMA and cumulative drops vs steps, mean over seeds with a min-max band "
                                    f"(paper {exp.paper_figure}); stars: the paper's values."}],
            "data": ["data/curves.csv"] + [f"data/runs/{j.key}.csv" for j in jobs],
            "notes": notes,
            "paper": {m: [dataclasses.asdict(x) for x in paper.training_numbers(cfg.name, m) if x] for m in curves}}


def _table_command(cfg: ExperimentConfig, jobs: list[RunJob]) -> str:
    """The ``tsigl experiment`` command that gives every run in ``jobs``: the table's seeds and methods, which
    a call with ``--methods`` or ``--seeds`` adds to runs finished by earlier calls in the folder. When the
    methods have different seeds, no one command gives exactly these runs; this one gives them all."""
    if not jobs:
        return cfg.command()
    exp = cfg.experiment
    methods = tuple(m for m in exp.methods if any(j.method == m for j in jobs))
    seeds = tuple(sorted({j.seed for j in jobs}))
    return dataclasses.replace(cfg, seeds=seeds, methods=None if methods == tuple(exp.methods) else methods).command()


def _summarize_deploy(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_deploy_bars, plot_training_comparison

    cfg = p.config
    results: dict[str, Any] = {}
    csv_rows, tables, head, bars, figures, data = [], [], [], {}, [], ["data/deploy.csv"]
    for skill in ("skill2", "skill3"):
        evs = {_eval_label(e): e for e in p.evals if e["skill"] == skill}
        res = {k: json.loads(e["file"].read_text())["result"]["objects"] for k, e in evs.items()}
        ft, km = res.pop("ftodg"), res.pop("ftodg-kmax")
        tr = res
        data += [f"data/eval/{e['file'].name}" for e in evs.values()]
        rows, bars[skill], results[skill] = [], {}, {}
        for obj in paper.DEPLOY_OBJECTS:
            f = ft[obj]
            ts = [tr[k][obj]["mean_consecutive_successes"] for k in tr]
            k_max = km[obj]
            csv_rows.append({"skill": skill, "policy": "ftodg", "run": "", "object": obj, **f})
            csv_rows.append({"skill": skill, "policy": "ftodg-kmax", "run": "", "object": obj, **k_max})
            for k in tr:
                csv_rows.append({"skill": skill, "policy": "tsigl", "run": k, "object": obj, **tr[k][obj]})
            pf, pt = paper.DEPLOY[(skill, "ftodg", obj)], paper.DEPLOY[(skill, "tsigl", obj)]
            t_mean = float(np.mean(ts))
            gain = 100 * (t_mean / f["mean_consecutive_successes"] - 1) if f["mean_consecutive_successes"] > 0 else None
            rows.append([obj, _fmt(f["mean_consecutive_successes"], 1), pf.cell(),
                         _fmt(k_max["mean_consecutive_successes"], 1), _mean_std(ts, 1), pt.cell(),
                         "—" if gain is None else f"{gain:+.0f} %", f"{100 * (pt.value / pf.value - 1):+.0f} %",
                         f"{f['drops']} / {k_max['drops']} / {', '.join(str(tr[k][obj]['drops']) for k in tr)}"])
            bars[skill][obj] = {"ftodg": (f["mean_consecutive_successes"], f["std"]),
                                "tsigl": (t_mean, float(np.std(ts)) if len(ts) > 1 else tr[next(iter(tr))][obj]["std"]),
                                "paper_ftodg": pf.value, "paper_tsigl": pt.value}
            results[skill][obj] = {"ftodg": f["mean_consecutive_successes"],
                                   "ftodg_kmax": k_max["mean_consecutive_successes"],
                                   "tsigl_per_run": ts, "tsigl_mean": t_mean,
                                   "gain_percent": gain, "paper_ftodg": pf.value, "paper_tsigl": pt.value}
            head.append({"what": f"{skill.replace('skill', 'Skill ')} {obj}: FTODG / TSIGL",
                         "ours": f"{_fmt(f['mean_consecutive_successes'])} / {_fmt(t_mean)}",
                         "paper": f"{pf.value} / {pt.value}", "source": pt.source.split(",")[0]})
        jobs = [j for j in p.runs if j.skill == skill]
        tables.append({
            "title": f"{skill.replace('skill', 'Skill ')} ({DEPLOY_TASKS[skill][0]}): mean consecutive successes at "
                     f"the first reset of each env",
            "columns": ["object", "FTODG (ours)", "FTODG (paper)", "FTODG at K_max (ours)", "TSIGL (ours)",
                        "TSIGL (paper)", "gain (ours)", "gain (paper)", "drops FTODG / K_max / TSIGL runs (ours)"],
            "rows": rows,
            "notes": ["FTODG: fixed mid-range gains (the paper's baseline); FTODG at K_max: every gain at its "
                      "largest value, a policy with nothing learnt. Gains are TSIGL over mid-gain FTODG.",
                      f"TSIGL: mean ± std over {len(tr)} trained run(s) ({', '.join(tr)}); "
                      f"{cfg.eval_envs or cfg.envs} envs per object, evaluation seed {cfg.eval_seed}"
                      + (f", at most {cfg.eval_max_steps} control steps" if cfg.eval_max_steps else "") + ".",
                      f"Paper: Fig. 8 table; {paper.DEPLOY_GAIN[skill].text} ({paper.DEPLOY_GAIN[skill].source})."]})
        new = [j for j in jobs if not j.reused]
        if new:
            curves = _curves(new, p.out / "data" / skill)
            fig = f"learning_curves_{skill}.png"
            plot_training_comparison(curves, p.out / fig, labels=METHOD_LABELS, envs=cfg.envs,
                                     title=f"TSIGL training, {DEPLOY_TASKS[skill][0]}")
            figures.append({"file": fig, "caption": f"Training of the {skill} TSIGL runs that were evaluated."})
            data += [f"data/{skill}/curves.csv"] + [f"data/{skill}/runs/{j.key}.csv" for j in new]
    _write_csv(p.out / "data" / "deploy.csv", csv_rows)
    plot_deploy_bars(bars, p.out / "deploy.png", title="Deployment on the evaluation objects")
    figures.insert(0, {"file": "deploy.png", "caption": "Mean consecutive successes at the first reset per object; "
                                                        "bars ours (±std), black/grey ticks the paper's (Fig. 8)."})
    notes = _budget_notes(p.runs, {t: b for t, b in DEPLOY_TASKS.values()})
    return {"tables": tables, "headline": head, "results": results, "figures": figures, "data": data, "notes": notes,
            "paper": {f"{s}/{pol}/{o}": dataclasses.asdict(v) for (s, pol, o), v in paper.DEPLOY.items()}}


def _summarize_step(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_step_response, plot_training_comparison

    cfg = p.config
    series, rows, head, results, csv_cols = {}, [], [], {}, {}
    for k, st in enumerate(p.steps):
        res = json.loads(st["file"].read_text())["result"]
        E = np.array(res["error"], dtype=float)  # (N, T)
        t = np.array(res["t"])
        label = "FTODG (fixed gains)" if st["run"] is None else f"TSIGL ({st['run'].key})"
        style = "ftodg" if st["run"] is None else ("tsigl" if k == 1 else None)
        with np.errstate(all="ignore"), _quiet_nan():
            mean, lo, hi = np.nanmean(E, 0), np.nanmin(E, 0), np.nanmax(E, 0)
        series[label] = {"t": t.tolist(), "mean": mean.tolist(), "lo": lo.tolist(), "hi": hi.tolist(), "style": style}
        csv_cols[f"{label} mean"] = mean
        last = t >= t[-1] - 1.0
        with _quiet_nan():
            final_err = float(np.nanmean(E[:, last]))
            within = np.where((E <= res["delta"]).any(1), t[np.argmax(E <= res["delta"], axis=1)], np.nan)
            t_reach = float(np.nanmean(within)) if np.isfinite(within).any() else None
        reached = int(np.isfinite(within).sum())
        rows.append([label, _fmt(float(np.nanmean(E[:, 0])), 3), _fmt(final_err, 3),
                     _fmt(float(np.nanmean(np.abs(E))), 3), f"{reached}/{len(E)}",
                     "—" if t_reach is None else f"{t_reach:.2f}", str(res["dropped"])])
        results[label] = {"initial_error_rad": float(np.nanmean(E[:, 0])), "final_error_rad": final_err,
                          "mean_error_rad": float(np.nanmean(E)), "envs_reaching_delta": reached,
                          "time_to_delta_s": t_reach, "dropped": res["dropped"]}
        head.append({"what": f"step response, {label}: error over the last 1 s", "ours": f"{_fmt(final_err, 3)} rad",
                     "paper": paper.STEP_RESPONSE.cell(), "source": paper.STEP_RESPONSE.source})
    delta = json.loads(p.steps[0]["file"].read_text())["result"]["delta"]
    plot_step_response(series, p.out / "step_response.png", delta=delta,
                       title=f"tuna can, goal step {cfg.step_angle} rad about {tuple(cfg.step_axis)}")
    t = next(iter(series.values()))["t"]
    _write_csv(p.out / "data" / "step_response.csv",
               [{"t": t[i], **{k: float(v[i]) for k, v in csv_cols.items()}} for i in range(len(t))])
    table = {"title": f"Step response: tuna can, goal rotation {cfg.step_angle} rad about {tuple(cfg.step_axis)}, "
                      f"{cfg.step_envs} envs",
             "columns": ["policy", "error at t=0 (rad)", "error over the last 1 s (rad)", "mean error (rad)",
                         f"envs reaching δ = {delta} rad", "time to δ (s)", "drops"],
             "rows": rows,
             "notes": [f"Paper: {paper.STEP_RESPONSE.text} ({paper.STEP_RESPONSE.source}).",
                       "Errors are means over envs (randomized physics, observation and action noise as in "
                       "training); an env's values after a drop are left out."]}
    figures = [{"file": "step_response.png", "caption": "Orientation error after one goal step, mean over envs with "
                                                        "a min-max band (paper Fig. 9)."}]
    data = ["data/step_response.csv"] + [f"data/step/{st['file'].name}" for st in p.steps]
    new = [j for j in p.runs if not j.reused]
    if new:
        curves = _curves(new, p.out / "data" / "skill3")
        plot_training_comparison(curves, p.out / "learning_curves_skill3.png", labels=METHOD_LABELS, envs=cfg.envs,
                                 title="TSIGL training, skill3-reorient")
        figures.append({"file": "learning_curves_skill3.png", "caption": "Training of the skill 3 TSIGL runs used."})
        data += ["data/skill3/curves.csv"] + [f"data/skill3/runs/{j.key}.csv" for j in new]
    return {"tables": [table], "headline": head, "results": results, "figures": figures, "data": data,
            "notes": _budget_notes(p.runs, {DEPLOY_TASKS["skill3"][0]: DEPLOY_TASKS["skill3"][1]}),
            "paper": {"step_response": dataclasses.asdict(paper.STEP_RESPONSE)}}


@contextlib.contextmanager
def _quiet_nan():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def markdown_tables(summary: dict[str, Any]) -> str:
    """``table.md``: every table of ``summary`` (ours beside the paper's), its notes and the command."""
    lines = [f"# {summary['title']}", "", f"Paper: {summary['paper_figure']}. Command: `{summary['command']}`", ""]
    for t in summary["tables"]:
        lines += [f"## {t['title']}", "", "| " + " | ".join(t["columns"]) + " |",
                  "|" + "|".join("---" for _ in t["columns"]) + "|"]
        lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in t["rows"]]
        lines.append("")
        lines += [f"- {n}" for n in t.get("notes", [])]
        lines.append("")
    if summary.get("notes"):
        lines += [f"- {n}" for n in summary["notes"]] + [""]
    return "\n".join(lines)
