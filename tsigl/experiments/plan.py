"""What one call of an experiment will do, as typed job records, validated before any work starts.

:func:`plan` turns an :class:`~tsigl.experiments.catalog.ExperimentConfig` into a :class:`Plan`: the
training runs (:class:`TrainJob`, new or reused), the deploy evaluations (:class:`EvalJob`), the step
responses (:class:`StepJob`) and the Skill 1 objects. It checks the methods and that every run folder
left by an earlier call holds the same run. The helpers read a run folder's state: the iterations its
newest checkpoint completed and the env-steps/s its iterations logged.
"""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tsigl import jsonio
from tsigl.experiments.catalog import DEPLOY_TASKS, ExperimentConfig, _task_overrides


@dataclass(frozen=True)
class TrainJob:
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


RunJob = TrainJob
"""The name :class:`TrainJob` had before the job records were typed."""


@dataclass(frozen=True)
class EvalJob:
    """One deploy evaluation: a policy on the evaluation objects of a skill's task."""

    skill: str
    task: str
    policy: str
    """"ftodg" (fixed gains) or "trained"."""
    run: TrainJob | None
    """The trained run ("trained"), None for "ftodg"."""
    file: Path
    """Where its result is cached, with the settings that produced it."""
    ftodg_action: float | None = None
    """The fixed action of an "ftodg" evaluation; None = the mid-gain baseline's."""
    objects: tuple[str, ...] | None = None
    """The objects it runs on; None = the evaluation objects. A best-fixed search level runs on the
    training objects."""
    best_of: tuple[EvalJob, ...] = ()
    """best-fixed: the search levels (evaluations on the training objects) whose best action this one
    deploys (:func:`tsigl.experiments.best_fixed.pick_best`); it runs once they have."""
    method: str = "tsigl"
    """The method whose filter the gains go through (fixed gains) or that trained the run."""

    @property
    def is_search(self) -> bool:
        """A level of the best-fixed search (on the training objects), not a deploy evaluation."""
        return self.objects is not None


@dataclass(frozen=True)
class StepJob:
    """One step response (skill 3, the tuna can): fixed-gain FTODG or a trained run."""

    policy: str
    """"ftodg" (fixed gains) or "trained"."""
    run: TrainJob | None
    file: Path
    task: str = "skill3-reorient"


@dataclass
class Plan:
    config: ExperimentConfig
    runs: list[TrainJob] = field(default_factory=list)
    evals: list[EvalJob] = field(default_factory=list)
    """deploy: the evaluations per skill: FTODG at mid gains and at K_max, the best-fixed search levels and
    the best one, then the trained runs."""
    steps: list[StepJob] = field(default_factory=list)
    """step-response: FTODG then the trained runs."""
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


def _check_run_dir(job: TrainJob, cfg: ExperimentConfig) -> None:
    """A run folder left by an earlier call must hold the same run; raise before any work if not.

    The task settings are compared as ``tsigl train --resume`` compares them, so a folder trained under
    other defaults (an older goal range, say) is refused rather than silently reused as finished.
    """
    from tsigl.rl.train import check_resumable, check_same_task
    from tsigl.tasks.registry import task_config

    check_resumable(job.dir)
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


def _training_job(cfg: ExperimentConfig, method: str, seed: int) -> TrainJob:
    """The run of ``method`` and ``seed`` in a method comparison, at the plan's budget, in ``out/runs``."""
    exp = cfg.experiment
    return TrainJob(f"{method}-s{seed}", exp.task, method, seed, cfg.steps or exp.default_steps, cfg.envs,
                  _ppo_for(cfg, method), cfg.out_dir / "runs" / f"{method}-s{seed}")


def _run_seeds(root: Path, method: str) -> list[int]:
    """Seeds of the ``<method>-s<seed>`` run folders under ``root``, ascending (none if it is missing)."""
    prefix = f"{method}-s"
    names = [d.name for d in root.iterdir() if d.is_dir()] if root.is_dir() else []
    return sorted(int(n[len(prefix):]) for n in names if n.startswith(prefix) and n[len(prefix):].isdigit())


def deploy_method(cfg: ExperimentConfig) -> str:
    """The one method a deploy (or step-response) experiment compares with fixed gains through its filter."""
    methods = cfg.methods or cfg.experiment.methods
    if len(methods) != 1 and cfg.methods:
        raise ValueError(f"{cfg.name} compares one method's learnt gains with fixed gains through its filter; "
                         f"give one --methods, got {', '.join(methods)}")
    return methods[0]


def _reused_job(skill: str, path: str, k: int, cfg: ExperimentConfig, method: str) -> TrainJob:
    """Run folder ``path`` as the ``k``-th reused run of ``skill``; it must be a run of ``method``."""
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
    if rc.get("method") != method:
        raise ValueError(f"run {path!r} was trained with method {rc.get('method')!r}, but this {cfg.name} compares "
                         f"{method!r} (--methods {rc.get('method')} compares that one)")
    ppo = ppo_from_dict(rc["ppo"])
    return TrainJob(f"{skill}-{rc['method']}-reused{k}", task, rc["method"], int(rc.get("seed", 0)),
                  int(rc.get("steps_per_env", 0)), int(rc["envs"]), ppo, d, reused=True, skill=skill)


def _best_fixed_jobs(skill: str, task: str, cfg: ExperimentConfig, method: str) -> list[EvalJob]:
    """The best-fixed search through ``method``'s filter, one evaluation per grid level on the task's
    training objects, then the evaluation of the best level on the evaluation objects."""
    from tsigl.experiments.best_fixed import levels
    from tsigl.tasks.registry import task_config

    train = task_config(task, **_task_overrides(cfg)).object_names
    d = cfg.out_dir / "data" / "eval"
    search = tuple(EvalJob(skill, task, "ftodg", None, d / f"{skill}-search{a:+.3f}.json", ftodg_action=a,
                           objects=train, method=method) for a in levels(cfg.search_levels))
    return [*search, EvalJob(skill, task, "ftodg", None, d / f"{skill}-ftodg-best.json", best_of=search,
                             method=method)]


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
        method = deploy_method(cfg)
        by_skill: dict[str, list[TrainJob]] = {}
        for skill in skills:
            task, budget = DEPLOY_TASKS[skill]
            reused = [path for s, path in cfg.runs if s == skill]
            if reused:
                jobs = [_reused_job(skill, path, k + 1, cfg, method) for k, path in enumerate(reused)]
            else:
                jobs = [TrainJob(f"{skill}-{method}-s{s}", task, method, s, cfg.steps or budget, cfg.envs,
                               _ppo_for(cfg, method), out / "runs" / f"{skill}-{method}-s{s}", skill=skill)
                        for s in cfg.seeds]
            by_skill[skill] = jobs
            p.runs.extend(jobs)
        if exp.kind == "deploy":
            for skill in skills:
                task = DEPLOY_TASKS[skill][0]
                d = out / "data" / "eval"
                p.evals.append(EvalJob(skill, task, "ftodg", None, d / f"{skill}-ftodg.json", method=method))
                # every gain at K_max: a policy with nothing learnt, the bar a learnt policy must clear
                p.evals.append(EvalJob(skill, task, "ftodg", None, d / f"{skill}-ftodg-kmax.json", ftodg_action=1.0,
                                       method=method))
                p.evals.extend(_best_fixed_jobs(skill, task, cfg, method))
                for job in by_skill[skill]:
                    p.evals.append(EvalJob(skill, task, "trained", job, d / f"{job.key}.json", method=method))
        else:
            p.steps.append(StepJob("ftodg", None, out / "data" / "step" / "ftodg.json"))
            for job in by_skill["skill3"]:
                p.steps.append(StepJob("trained", job, out / "data" / "step" / f"{job.key}.json"))
    for job in p.runs:
        if not job.reused:
            _check_run_dir(job, cfg)
    return p


def _measured_speed(run_dir: Path) -> float | None:
    """Median env-steps/s over the iterations a run's ``metrics.jsonl`` logged; None before the first."""
    rows = jsonio.read_jsonl(run_dir / "metrics.jsonl", missing_ok=True)
    sps = [r["steps_per_s"] for r in rows if r.get("steps_per_s")]
    return float(statistics.median(sps)) if sps else None

