"""The experiments (the paper's studies and ours) and the config of one call: what ``tsigl experiment NAME`` runs.

:data:`EXPERIMENTS` defines every experiment (kind, title, the paper's figure, its task and methods);
:class:`ExperimentConfig` is one call's settings, validated when it is made, with the equivalent command
line. :data:`DEPLOY_TASKS` names the training task and budget of each skill that deploy and step-response
train, and :data:`METHOD_LABELS` the methods as the tables and figures name them.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tsigl.experiments.files import _jsonable
from tsigl.tasks.methods import METHOD_RECORDS
from tsigl.tasks.methods import PAPER_BUDGET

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
    """Methods compared (a "training" experiment), each a key of tsigl.tasks.base.METHODS; a "deploy"
    experiment runs one of them, the first by default."""
    default_steps: int | None = None
    """The paper's budget, control steps per env (40k for skill 2, 25k for skill 3)."""
    description: str = ""


#: skill key -> (training task, the paper's budget in control steps per env)
DEPLOY_TASKS: dict[str, tuple[str, int]] = {
    "skill2": ("skill2-reposition", PAPER_BUDGET["skill2-reposition"]),
    "skill3": ("skill3-reorient", PAPER_BUDGET["skill3-reorient"]),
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
                           "direction, solved by DAQP (tsigl-friction); and the contact-normal filter "
                           "(tsigl-safe): friction rows (μ = 0.6, 8 faces) and a 1 N normal-force floor about "
                           "the contact normal the fingertips sense, with the VF target ramped to a new goal at "
                           "4 cm/s, started from the grasps that pass the grasp screen "
                           "(docs/findings/safe-filter.md). Drops under the paper's filter came right "
                           "after goal steps, with commanded forces outside the friction cone about the real "
                           "contact normal."),
    Experiment("safety-skill3", "training", "Skill 3: the paper's CBF vs our contact-normal filter (not in the paper)",
               "not in the paper", task="skill3-reorient", methods=("tsigl", "tsigl-safe"), default_steps=25000,
               description="Our extension, same Skill 3 training as the paper's: the paper's force band alone "
                           "(tsigl) and the contact-normal filter (tsigl-safe): friction rows (μ = 0.6, 8 faces) "
                           "and a 1 N normal-force floor about the contact normal the fingertips sense, started "
                           "from the screened grasps (every four-finger grasp passes the screen). Skill 3's goals "
                           "are rotations, so the goal ramp of skill 2 does not apply."),
    Experiment("deploy", "deploy", "Deployment: trained TSIGL vs fixed-gain FTODG", "§4.2.4, Fig. 8",
               methods=("tsigl", "tsigl-friction", "tsigl-safe"), default_steps=None,
               description="Mean consecutive successes at the first reset of each env, per evaluation "
                           "object, for Skill 2 (skill2-reposition) and Skill 3 (skill3-reorient). FTODG: "
                           "every action 0, i.e. mid-range gains, through the same CBF filter; FTODG at K_max "
                           "(ours): every action 1, a policy with nothing learnt; best fixed (ours): the "
                           "uniform gain level, of a grid from 0 to K_max, that does best on the training "
                           "objects. One method at a time (--methods, default tsigl, the paper's filter): its "
                           "learnt gains against fixed gains through its own filter."),
    Experiment("step-response", "step", "Step response: one orientation step on the tuna can", "§4.2.4, Fig. 9",
               methods=("tsigl",), default_steps=DEPLOY_TASKS["skill3"][1],
               description="The object's orientation error after one fixed goal rotation, trained Skill 3 "
                           "TSIGL vs fixed-gain FTODG."),
)}

#: How tables and figures name each method (its record's ``label``) and the fixed-gain baseline.
METHOD_LABELS: dict[str, str] = {**{n: m.label for n, m in METHOD_RECORDS.items()}, "ftodg": "FTODG (fixed gains)"}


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
    """Restrict a training experiment to these of its methods; None = all of them. deploy: the one method
    whose learnt gains and fixed gains it compares; None = the paper's "tsigl"."""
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
    search_levels: int = 9
    """deploy: levels of the best-fixed grid, gains 0 … K_max evenly spaced (tsigl.experiments.best_fixed)."""
    search_envs: int = 16
    """deploy: environments per training object in each level of the best-fixed search."""
    search_max_steps: int = 400
    """deploy: control steps per training object in each level of the best-fixed search."""
    step_envs: int = 8
    """step-response: envs that run the same goal step (randomized physics); the plot shows their mean."""
    step_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """step-response: axis of the goal rotation, world frame (our choice: the palm normal)."""
    step_angle: float = 0.25
    """step-response: angle of the goal rotation, rad (beyond the skill-3 training goals, which reach
    :data:`tsigl.tasks.skills.SKILL3_GOAL_ROT_MAX` rad)."""
    step_time: float = 4.0
    """step-response: how long the step is followed, s (the paper's T)."""
    threads: int | None = None
    """Simulator threads (None = every core; with ``parallel`` > 1, the cores shared among the runs)."""
    parallel: int | None = None
    """Training runs side by side on this machine, each in its own process (None = one after another in this
    process, unless ``calibrate`` with ``threads`` None chooses from a measurement;
    :mod:`tsigl.experiments.side_by_side`)."""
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
        for fname in ("steps", "envs", "eval_envs", "eval_max_steps", "step_envs", "threads", "parallel",
                      "search_envs", "search_max_steps"):
            v = getattr(self, fname)
            if v is not None and (not isinstance(v, int) or v < 1):
                raise ValueError(f"{fname} must be a positive integer, got {v!r}")
        if not isinstance(self.search_levels, int) or self.search_levels < 2:
            raise ValueError(f"search_levels must be an integer >= 2, got {self.search_levels!r}")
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
                       ("--threads", self.threads), ("--parallel", self.parallel)):
            if v is not None:
                a += [opt, str(v)]
        if self.experiment.kind == "deploy":
            base = ExperimentConfig(self.name)
            for opt, f in (("--search-levels", "search_levels"), ("--search-envs", "search_envs"),
                           ("--search-max-steps", "search_max_steps")):
                if getattr(self, f) != getattr(base, f):
                    a += [opt, str(getattr(self, f))]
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


def _task_overrides(cfg: ExperimentConfig, objects: bool = True) -> dict[str, Any]:
    """TaskConfig overrides of every task the experiment builds (``objects=False``: without "objects")."""
    out = dict(cfg.task_overrides)
    if cfg.threads:
        out["threads"] = cfg.threads
    if not objects:
        out.pop("objects", None)
    return out
