"""PPO training with rsl_rl (Isaac Lab's Shadow Hand rsl_rl settings, the paper publishing none).

``train(task, method, envs, steps, seed, out, resume)``; ``steps`` is the number of control steps *per
env* (rounded up to whole rollouts of :attr:`PPOConfig.num_steps_per_env`); the total env steps are
``envs × steps``. Writes to ``out``:

- ``config.json``: task name, method, resolved TaskConfig, each object's grasp file, PPO dict, envs,
  steps, seed, iterations;
- ``metrics.jsonl``: one line per iteration: env steps, success EMA (factor 0.1 at resets) overall and per
  object (``consecutive_successes_ema/<object>``), cumulative drops, CBF changed fraction and ε > 0 count,
  mean reward terms ``reward/<name>``, losses, steps/s;
- ``tb/``: TensorBoard scalars of the same;
- ``model_<it>.pt`` every ``save_interval`` iterations and at the end (rsl_rl checkpoint + our counters).

A *policy-only* checkpoint (:func:`write_policy_checkpoint`, what ``tsigl archive`` keeps of a finished
run) holds the actor alone: a seventh of the size, enough for evaluation, deployment and rendering, not
for resuming. :func:`policy_digest` names a policy by its weights, so the same policy in either file has
the same digest.

``resume=True`` loads the newest checkpoint in ``out`` and continues from the next iteration, dropping
the metric lines written after it (at most one save interval is lost). It keeps the run's PPO settings
from its ``config.json``, so a method's PPO overrides stay in force. A checkpoint holds the env's whole
state and the random streams (:mod:`tsigl.rl.snapshot`), so the resumed run is the uninterrupted one, bit
for bit; from an older checkpoint every episode restarts (metrics mark ``"resumed_episodes"``).

Methods (:data:`tsigl.tasks.base.METHODS`) set TaskConfig fields; the PPO settings a method implies are in
:data:`METHOD_PPO`, applied over the given :class:`PPOConfig` and recorded (resolved) in ``config.json``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tsigl import jsonio
from tsigl.runfolder import holding
from tsigl.rl.snapshot import SPEED_ONLY_FIELDS, env_state, load_env_state
from tsigl.rl.threads import UpdateThreads, torch_threads
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.base import END_TO_END_METHODS, TaskConfig, check_method
from tsigl.tasks.config import VERSION_1_FIELDS, flatten_settings, setting_defaults
from tsigl.tasks.methods import METHOD_RECORDS, PAPER_F_D_SCALES, method_revision
from tsigl.tasks.registry import REGISTRY, make_task, task_config


#: the policy's action distributions (:attr:`PPOConfig.distribution`)
DISTRIBUTIONS: tuple[str, ...] = ("gaussian", "beta")


@dataclass(frozen=True)
class PPOConfig:
    """PPO + GAE (rsl_rl), Isaac Lab's Shadow Hand values (the paper publishes none)."""

    num_steps_per_env: int = 16
    """Rollout length per env, control steps."""
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    learning_rate: float = 5e-4
    schedule: str = "adaptive"
    desired_kl: float = 0.016
    clip_param: float = 0.2
    entropy_coef: float = 0.005
    value_loss_coef: float = 1.0
    gamma: float = 0.99
    lam: float = 0.95
    max_grad_norm: float = 1.0
    hidden_dims: tuple[int, ...] = (512, 512, 256, 128)
    """Hidden layers of the actor's and the critic's MLPs (Isaac Lab's Shadow Hand config). [256, 128, 64]
    updates about 5 times faster on one thread, but TSIGL's skill 2 trained worse with it and 2.5 ms physics
    over the first 8k steps (two seeds, against the shipped reference runs: success EMA 2-3 lower, per-goal
    rate 0.015-0.02 lower, more drops; docs/findings/training-speed.md), so the paper's size stays until the
    smaller network is shown to learn as well on its own."""
    activation: str = "elu"
    obs_normalization: bool = True
    init_std: float = 1.0
    """Initial std of the Gaussian, in action units (``distribution="gaussian"`` only)."""
    distribution: str = "gaussian"
    """The policy's action distribution. "gaussian" (the paper's and Isaac Lab's): its samples and its
    mean may leave [-1, 1], where the task clips them, so a policy that pushes its mean past a bound
    no longer explores there and PPO has no reason to shrink the std. "beta" (ours, not the paper's;
    rsl_rl's BetaDistribution rescaled to [-1, 1]): every sample and the mean lie inside the bounds,
    and a gain held at a bound still has noise on the inside."""
    save_interval: int = 50
    """Checkpoint every this many iterations."""

    def __post_init__(self) -> None:
        for name in ("num_steps_per_env", "num_learning_epochs", "num_mini_batches", "save_interval"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"PPO {name} must be an integer >= 1, got {v!r}")
        for name in ("learning_rate", "desired_kl", "clip_param", "max_grad_norm", "init_std", "value_loss_coef"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PPO {name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.entropy_coef, (int, float)) and math.isfinite(self.entropy_coef)
                and self.entropy_coef >= 0):
            raise ValueError(f"PPO entropy_coef must be >= 0, got {self.entropy_coef!r}")
        for name in ("gamma", "lam"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise ValueError(f"PPO {name} must lie in (0, 1], got {v!r}")
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"PPO distribution must be one of {', '.join(map(repr, DISTRIBUTIONS))}, "
                             f"got {self.distribution!r}")
        if self.distribution != "gaussian" and self.init_std != PPOConfig.init_std:  # the field's default
            raise ValueError(f"PPO init_std applies to distribution 'gaussian' only, not {self.distribution!r}")
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"PPO schedule must be 'adaptive' or 'fixed', got {self.schedule!r}")
        if not self.hidden_dims or not all(isinstance(h, int) and h >= 1 for h in self.hidden_dims):
            raise ValueError(f"PPO hidden_dims must be positive integers, got {self.hidden_dims!r}")

    def to_rsl_rl(self) -> dict[str, Any]:
        model = {"class_name": "MLPModel", "hidden_dims": list(self.hidden_dims), "activation": self.activation,
                 "obs_normalization": self.obs_normalization}
        return {
            "num_steps_per_env": self.num_steps_per_env,
            "save_interval": self.save_interval,
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "check_for_nan": True,
            "algorithm": {
                "class_name": "PPO", "num_learning_epochs": self.num_learning_epochs,
                "num_mini_batches": self.num_mini_batches, "learning_rate": self.learning_rate,
                "schedule": self.schedule, "desired_kl": self.desired_kl, "clip_param": self.clip_param,
                "entropy_coef": self.entropy_coef, "value_loss_coef": self.value_loss_coef, "gamma": self.gamma,
                "lam": self.lam, "max_grad_norm": self.max_grad_norm, "use_clipped_value_loss": True,
            },
            "actor": {**model, "distribution_cfg": self._distribution_cfg()},
            "critic": dict(model),
        }

    def _distribution_cfg(self) -> dict[str, Any]:
        if self.distribution == "beta":
            return {"class_name": "BetaDistribution", "action_range": [-1.0, 1.0]}
        return {"class_name": "GaussianDistribution", "init_std": self.init_std}


#: PPO settings a method implies, over the given PPOConfig (its record's ``ppo``). soft3 is "soft1 with a
#: higher γ" (paper; the value is ours): γ = 0.995 doubles the effective horizon 1/(1 − γ) from 100 to 200
#: control steps (5 to 10 s at 20 Hz), from about one goal's T = 4 s to two and a half, so the drop penalty
#: and later goals weigh more.
METHOD_PPO: dict[str, dict[str, Any]] = {n: dict(m.ppo) for n, m in METHOD_RECORDS.items() if m.ppo}


def ppo_overrides(pairs: list[str] | tuple[str, ...], method: str = "tsigl") -> PPOConfig:
    """The default :class:`PPOConfig` with ``KEY=VALUE`` overrides (the CLI's ``--ppo``), e.g.
    ``["init_std=0.3", "hidden_dims=256,128"]``. Unknown keys, unparsable values, keys set twice and keys
    that ``method`` fixes (:data:`METHOD_PPO`) are one-line ValueErrors."""
    from tsigl.overrides import parse_overrides

    fixed = {k: f"method {method!r} sets {k} = {v}" for k, v in METHOD_PPO.get(method, {}).items()}
    return PPOConfig(**parse_overrides(PPOConfig, pairs, "PPO", fixed))


def method_ppo(method: str, ppo: PPOConfig | None = None) -> PPOConfig:
    """``ppo`` (default :class:`PPOConfig`) with the settings ``method`` implies (:data:`METHOD_PPO`)."""
    check_method(method)
    return dataclasses.replace(ppo or PPOConfig(), **METHOD_PPO.get(method, {}))


def ppo_from_dict(d: dict[str, Any]) -> PPOConfig:
    """The :class:`PPOConfig` stored in a run's ``config.json`` (JSON lists back to tuples)."""
    return PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _checkpoints(out: Path) -> list[tuple[int, Path]]:
    found = []
    for p in out.glob("model_*.pt"):
        m = re.fullmatch(r"model_(\d+)\.pt", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def latest_checkpoint(out: str | Path) -> Path | None:
    cks = _checkpoints(Path(out))
    return cks[-1][1] if cks else None


CURVE_ONLY = "progress.json"
"""Written by ``tsigl archive --curves`` into each unfinished run it keeps without checkpoints: the run's settings
and learning curve so far, which show how far it got but cannot resume."""


def check_resumable(out: str | Path) -> None:
    """A one-line ValueError if run folder ``out`` is an unfinished run archived without its checkpoints, where a
    resume would silently start the run again over its shipped learning curve."""
    out = Path(out)
    if (out / CURVE_ONLY).is_file() and latest_checkpoint(out) is None:
        raise ValueError(f"{out} holds the learning curve of an unfinished run archived without checkpoints "
                         f"({CURVE_ONLY}); it cannot resume: train into another folder, or delete it to start again")


POLICY_ONLY_INFOS = ("success_ema", "drops_total", "success_ema_by_object")
"""The counters a policy-only checkpoint keeps of ``infos``; the env state and random streams are dropped."""


def _load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        ck = torch.load(path, weights_only=False, map_location="cpu")
    except Exception as e:  # a truncated or foreign file: name it rather than show torch's traceback
        raise ValueError(f"{path} is not a readable checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(ck, dict) or "actor_state_dict" not in ck:
        raise ValueError(f"{path} is not an rsl_rl checkpoint (no actor_state_dict)")
    return ck


def is_policy_only(path: str | Path) -> bool:
    """Whether the checkpoint at ``path`` holds only the policy (it cannot resume training)."""
    return bool(_load_checkpoint(path).get("policy_only"))


def write_policy_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Write the policy of checkpoint ``src`` to ``dst``: the actor's weights (with its observation
    normalizer and action std), the iteration and the run's counters; no critic, optimizer or env state."""
    ck = _load_checkpoint(src)
    infos = ck.get("infos") or {}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    torch.save({"actor_state_dict": ck["actor_state_dict"], "iter": ck.get("iter"), "policy_only": True,
                "infos": {k: infos[k] for k in POLICY_ONLY_INFOS if k in infos}}, tmp)
    tmp.replace(dst)
    return dst


def policy_digest(path: str | Path) -> str:
    """SHA-256 of the actor weights of checkpoint ``path`` (names, dtypes, shapes and values, in name
    order): equal for a full checkpoint and the policy-only one written from it."""
    import hashlib

    h = hashlib.sha256()
    for name, t in sorted(_load_checkpoint(path)["actor_state_dict"].items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def make_runner(env: TsiglVecEnv, ppo: PPOConfig):
    """rsl_rl's PPO runner for ``env``; the network dump rsl_rl prints is kept as ``runner.model_summary``
    (training writes it to ``model.txt`` in the run folder) instead of reaching the terminal, where it
    buried the progress bar and our results (``tsigl eval --json``)."""
    import io

    from rsl_rl.runners import OnPolicyRunner

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        runner = OnPolicyRunner(env, ppo.to_rsl_rl(), log_dir=None, device="cpu")
    runner.model_summary = buf.getvalue()
    return runner


#: TaskConfig fields added after runs were shipped, whose default differs from what those runs simulated:
#: the value a run's config.json means by leaving the field out (the hand model's noslip iterations).
FIELDS_BEFORE_THEY_EXISTED: dict[str, Any] = {"noslip_iterations": 10, **PAPER_F_D_SCALES, **VERSION_1_FIELDS}


def task_settings_diff(old_config: dict[str, Any], tcfg: TaskConfig) -> list[str]:
    """``"field old -> new"`` for each task setting where a run's ``config.json`` differs from ``tcfg``.

    ``threads`` is ignored: it changes speed, not the task. A field the run's file lacks (it was added to
    TaskConfig later) takes the value the code had before the field existed: :data:`FIELDS_BEFORE_THEY_EXISTED`
    where the field's default has changed since, else its class default.
    The grasp files each object starts from are compared too (``"grasp file of OBJ old -> new"``), where
    the run recorded them: a grasp change under the same settings is another task.
    """
    old_task = flatten_settings(old_config.get("task_config", {}))
    new_task = json.loads(json.dumps(tcfg.flat_dict(), default=list))
    for name, default in setting_defaults().items():
        if name not in old_task:
            old_task[name] = json.loads(json.dumps(FIELDS_BEFORE_THEY_EXISTED.get(name, default), default=list))
    diff = sorted(k for k in set(old_task) | set(new_task)
                  if k not in SPEED_ONLY_FIELDS and old_task.get(k) != new_task.get(k))

    def shown(d: dict[str, Any], k: str) -> str:
        return repr(d[k]) if k in d else "(absent)"

    lines = [f"{k} {shown(old_task, k)} -> {shown(new_task, k)}" for k in diff]
    # runs written before grasp files were recorded cannot be checked for them
    old_grasps = old_config.get("grasp_files")
    if old_grasps is not None:
        new_grasps = grasp_files(tcfg)
        lines += [f"grasp file of {o} {shown(old_grasps, o)} -> {shown(new_grasps, o)}"
                  for o in sorted(set(old_grasps) | set(new_grasps)) if old_grasps.get(o) != new_grasps.get(o)]
    return lines


#: Task settings a run's own evaluation does not take from its training: the size and seed of the run, its
#: objects (an evaluation names its own), speed, and what only training uses.
NOT_INHERITED_BY_EVALUATION: frozenset[str] = frozenset({"n_envs", "seed", "objects", "threads", "stagger_starts"})


def trained_task_settings(old_config: dict[str, Any], task: str, method: str) -> dict[str, Any]:
    """The task settings a run trained under that differ from ``task``'s defaults under ``method`` (for
    example ``--set k_max=8000``), with their values, so that an evaluation of its policy runs the task it
    learnt, not the defaults; {} for a run of another task. A field the run's file lacks takes the value the
    code had before it existed (:data:`FIELDS_BEFORE_THEY_EXISTED`, e.g. grasp version 1), else the default."""
    from tsigl.tasks.registry import task_config

    if old_config.get("task") != task:
        return {}
    base = task_config(task, method=method).flat_dict()
    stored = {**FIELDS_BEFORE_THEY_EXISTED, **flatten_settings(old_config.get("task_config", {}))}
    out = {}
    for name, default in base.items():
        if name in NOT_INHERITED_BY_EVALUATION or name not in stored:
            continue
        value = stored[name]
        if isinstance(default, tuple) and isinstance(value, list):
            value = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        if json.loads(json.dumps(value, default=list)) != json.loads(json.dumps(default, default=list)):
            out[name] = value
    return out


def grasp_files(tcfg: TaskConfig) -> dict[str, str]:
    """Per object of the task, the name of the grasp file it starts from (a hash of what made it), or with
    :attr:`TaskConfig.grasp_screen` that of the screen that chose among its grasps (it names the grasp file)."""
    from tsigl.tasks.grasp_screen import screen_file
    from tsigl.tasks.grasps import grasp_file

    if tcfg.grasp_screen:
        return {o: screen_file(o, tcfg.fingers, version=tcfg.grasp_version, hand=tcfg.hand, revision=tcfg.task_revision)
                for o in tcfg.object_names}
    return {o: grasp_file(o, tcfg.fingers, tcfg.grasp_version, tcfg.hand) for o in tcfg.object_names}


def check_same_task(old_config: dict[str, Any], tcfg: TaskConfig, what: str) -> None:
    """Raise :class:`OtherTaskError` (a ValueError, ``"{what}: its task settings differ: …"``) if the run's
    stored task is not ``tcfg``."""
    diff = task_settings_diff(old_config, tcfg)
    if diff:
        raise OtherTaskError(f"{what}: its task settings differ: {', '.join(diff)}; pass the run's values "
                         f"(--set KEY=VALUE) or start a new run")


class OtherTaskError(ValueError):
    """A run folder holds a run of another task (:func:`check_same_task`)."""


class TrainingInterrupted(KeyboardInterrupt):
    """Raised by :func:`train` on a SIGTERM or a Ctrl-C, once the last finished iteration is checkpointed."""


@contextlib.contextmanager
def _stop_requests():
    """While training: a SIGTERM or a first Ctrl-C asks to stop at the end of the current iteration (the
    yielded list then names the signal); a second Ctrl-C interrupts at once. Outside the main thread,
    where Python cannot take signals, nothing changes."""
    requested: list[str] = []
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum, frame):
        if requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        requested.append(signal.Signals(signum).name)
        print(f"{requested[0]}: stopping at the end of this iteration, once it is checkpointed "
              "(Ctrl-C again stops at once, losing the iterations since the last checkpoint)", file=sys.stderr)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield requested
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def train(task: str = "skill2-reposition", method: str = "tsigl", envs: int = 96, steps: int = 8000,
          seed: int = 0, out: str | Path = "runs/skill2", resume: bool = False, ppo: PPOConfig | None = None,
          progress: bool = True, max_iterations: int | None = None, update_threads: int | None = None,
          **task_overrides: Any) -> dict[str, Any]:
    """Train ``method`` on ``task`` and return the last iteration's metrics (plus ``out``, ``iterations``).

    Torch runs on one thread during rollouts (the simulator owns the cores then) and during the PPO update
    on ``update_threads``, by default the simulator's threads, back to one for the rest of the run if an
    update is slowed by another process (:class:`tsigl.rl.threads.UpdateThreads`). The count changes the
    update's floating-point sums in the last bits, not the algorithm; every iteration's count is in
    ``metrics.jsonl``.

    ``max_iterations`` stops early after that many iterations in this call (for tests of resume).
    A SIGTERM or Ctrl-C ends the current iteration, checkpoints it and raises :class:`TrainingInterrupted`,
    so that ``resume=True`` loses nothing.
    """
    # validate the method and the task before anything is written
    tcfg = task_config(task, method=method, n_envs=envs, seed=seed, **task_overrides)
    # the caller's count is kept (and checked before anything is written); the default, the simulator's
    # threads once it exists, falls back to one thread under contention
    upd = UpdateThreads(update_threads, slow_factor=math.inf) if update_threads is not None else None
    if tcfg.gains_per_finger == 0 and method not in END_TO_END_METHODS:
        trainable = [t for t, (_, c) in REGISTRY.items() if c.gains_per_finger]
        raise ValueError(f"task {task!r} has no RL gains to train (FTODG only); tasks with gains: {', '.join(trainable)}")
    ppo_given = ppo is not None
    ppo = method_ppo(method, ppo)
    out = Path(out)
    # one writer per run folder (made here): a second train or resume of it while this one runs is refused
    with holding(out, "tsigl train"):
        if resume:  # before the task is built
            check_resumable(out)
        cfg_path = out / "config.json"
        revision = method_revision(method)
        if resume and cfg_path.exists():
            old = json.loads(cfg_path.read_text())
            if old["task"] != task or old["method"] != method or old["envs"] != envs:
                raise ValueError(f"cannot resume {out}: it holds task {old['task']}/{old['method']} with "
                                 f"{old['envs']} envs, not {task}/{method} with {envs}")
            # the task must be the one the run started with: a changed default or override would silently
            # continue a different task
            check_same_task(old, tcfg, f"cannot resume {out}")
            # the run keeps the PPO settings it started with (the method's overrides included)
            stored = ppo_from_dict(old["ppo"])
            if ppo_given and stored != ppo:
                diff = [f.name for f in dataclasses.fields(PPOConfig) if getattr(stored, f.name) != getattr(ppo, f.name)]
                raise ValueError(f"cannot resume {out}: its PPO settings differ in {', '.join(diff)}")
            ppo = stored
            # the same task settings (checked above): the run stays the revision it started as, although a
            # later revision that changed another skill's settings resumes it
            revision = int(old.get("method_revision", 1))
        iterations = max(1, math.ceil(steps / ppo.num_steps_per_env))
        config = {"task": task, "method": method, "method_revision": revision, "envs": envs,
                  "steps_per_env": steps, "seed": seed,
                  "iterations": iterations, "task_config": tcfg.to_dict(), "grasp_files": grasp_files(tcfg),
                  "ppo": dataclasses.asdict(ppo), "ppo_overrides": METHOD_PPO.get(method, {}), "rsl_rl": ppo.to_rsl_rl()}
        cfg_path.write_text(json.dumps(config, indent=2, default=list))

        torch.manual_seed(seed)
        np.random.seed(seed)
        env = TsiglVecEnv(make_task(task, config=tcfg))
        runner = make_runner(env, ppo)
        (out / "model.txt").write_text(runner.model_summary)
        if upd is None:
            upd = UpdateThreads(env.task.sim.config.n_threads)
        alg = runner.alg
        start_it = 0
        metrics_path = out / "metrics.jsonl"
        ck = latest_checkpoint(out) if resume else None
        episodes = None
        if ck is not None:
            if is_policy_only(ck):
                raise ValueError(f"{ck} holds only the policy (an archived run); training cannot resume from it. "
                                 "Resume from the original run folder, or train into a new --out")
            infos = runner.load(str(ck)) or {}
            start_it = runner.current_learning_iteration + 1
            if update_threads is None:
                # go on with the count the run had, so that it continues as if uninterrupted; checkpoints
                # written before the count was recorded trained on one thread
                upd = UpdateThreads(min(upd.n, int(infos.get("update_threads", 1))))
            episodes = _restore_rollout_state(env, infos, ck)
            if metrics_path.exists():  # drop lines of iterations after the checkpoint
                lines = [ln for ln in metrics_path.read_text().splitlines()
                         if ln.strip() and json.loads(ln)["iteration"] < start_it]
                metrics_path.write_text("".join(ln + "\n" for ln in lines))
        elif metrics_path.exists():
            metrics_path.unlink()

        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tb"), flush_secs=10)
        end_it = iterations if max_iterations is None else min(iterations, start_it + max_iterations)
        bar = None
        if progress:
            from tqdm import tqdm

            per_it = ppo.num_steps_per_env * envs
            bar = tqdm(total=iterations * per_it, initial=start_it * per_it, unit="step", dynamic_ncols=True)
        obs = env.get_observations()
        alg.train_mode()
        last: dict[str, Any] = {}
        with contextlib.ExitStack() as stack:
            stop = stack.enter_context(_stop_requests())
            stack.callback(writer.close)
            if bar is not None:
                stack.callback(bar.close)
            stack.callback(env.close)
            for it in range(start_it, end_it):
                env.stats.clear()
                n_threads = upd.n
                obs, losses, collect_s, learn_s = ppo_iteration(alg, env, obs, ppo.num_steps_per_env, n_threads)
                upd.record(learn_s)
                if upd.n != n_threads:
                    print(f"PPO update back on {upd.n} torch thread: {upd.why}", file=sys.stderr)
                runner.current_learning_iteration = it
                m = {"iteration": it, "env_steps": (it + 1) * ppo.num_steps_per_env * envs,
                     "steps_per_env": (it + 1) * ppo.num_steps_per_env, **env.stats.summary(),
                     **{f"loss/{k}": float(v) for k, v in losses.items()},
                     "learning_rate": float(alg.learning_rate),
                     "action_std": float(alg.get_policy().output_std.detach().mean()),
                     "collect_time": collect_s, "learn_time": learn_s, "update_threads": n_threads,
                     "steps_per_s": ppo.num_steps_per_env * envs / (collect_s + learn_s),
                     # "restored": the run goes on exactly as if uninterrupted. "restarted" (a checkpoint without
                     # the env's state): every episode restarted, and for a while only the short ones (early
                     # failures) end, so the success EMA dips after this row (the per-goal rate much less)
                     **({"resumed": True, "resumed_episodes": episodes} if it == start_it and start_it > 0 else {})}
                m = jsonio.finite(m)
                with metrics_path.open("a") as f:
                    f.write(jsonio.dumps(m) + "\n")
                for k, v in m.items():
                    if isinstance(v, (int, float)) and k != "iteration":
                        writer.add_scalar(k, v, it)
                if (it + 1) % ppo.save_interval == 0 or it == iterations - 1 or stop:
                    _save(runner, env, out, it, upd.n)
                if bar is not None:
                    bar.update(ppo.num_steps_per_env * envs)
                    bar.set_postfix(succ_ema=f"{env.stats.success_ema:.2f}", drops=env.stats.drops_total)
                last = m
                if stop:  # even after the last iteration: the caller (an experiment's next run) must stop too
                    raise TrainingInterrupted(f"{stop[0]}: stopped {out} after iteration {it + 1}/{iterations}, "
                                              f"checkpointed as model_{it}.pt; resume to go on from there")
        return {**last, "out": str(out), "iterations": iterations}


def _ppo_losses(update_result: Any) -> dict[str, float]:
    """The mean losses of one PPO update, in rsl-rl 5.x's convention whichever major version runs.

    rsl-rl 6 returns ``(losses, stats)`` and reports the entropy term as the loss ``-entropy``; 5.x
    returns the losses alone with ``entropy`` the mean entropy. Training is otherwise the same (the
    metrics.jsonl of one seed matched to the last digit under 5.5.2 and 6.1.0), so ``loss/entropy``
    stays the mean entropy and runs of either version compare.
    """
    if isinstance(update_result, tuple):
        losses = {k: float(v) for k, v in update_result[0].items()}
        if "entropy" in losses:
            losses["entropy"] = -losses["entropy"]
        return losses
    return {k: float(v) for k, v in update_result.items()}


def ppo_iteration(alg, env: TsiglVecEnv, obs, steps_per_env: int, update_threads: int):
    """One PPO iteration: a rollout of ``steps_per_env`` with torch on one thread, since the simulator's
    threads own the cores then, and the update with torch on ``update_threads``, since the simulator is
    idle then. Returns ``(obs, losses, collect_s, update_s)``."""
    t0 = time.perf_counter()
    with torch_threads(1):
        obs = collect_rollout(alg, env, obs, steps_per_env)
    t1 = time.perf_counter()
    with torch_threads(update_threads):
        losses = _ppo_losses(alg.update())
    return obs, losses, t1 - t0, time.perf_counter() - t1


def collect_rollout(alg, env: TsiglVecEnv, obs, steps: int):
    """One rollout of ``steps`` per env into the rsl_rl PPO ``alg``'s storage, then its returns; returns
    the last observation."""
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)
    return obs


def _save(runner, env: TsiglVecEnv, out: Path, it: int, update_threads: int) -> None:
    path = out / f"model_{it}.pt"
    tmp = out / f".model_{it}.pt.tmp"
    runner.current_learning_iteration = it
    runner.save(str(tmp), infos={
        "success_ema": env.stats.success_ema, "drops_total": env.stats.drops_total,
        "success_ema_by_object": dict(env.stats.group_ema),
        # the episodes in progress and the random streams: a resume goes on from here bit for bit
        "env_state": env_state(env), "torch_rng": torch.get_rng_state(), "numpy_rng": np.random.get_state(),
        "update_threads": update_threads})
    tmp.replace(path)


def _restore_rollout_state(env: TsiglVecEnv, infos: dict[str, Any], ck: Path) -> str:
    """Put the env and the random streams back as the checkpoint ``ck`` saved them; ``"restored"``, or
    ``"restarted"`` (printed, with why) where the checkpoint has no env state that fits this code, and
    only the counters carry over while every episode starts afresh."""
    why = "it predates saving the env's state"
    if "env_state" in infos:
        try:
            load_env_state(env, infos["env_state"])
        except ValueError as e:
            why = f"its env state does not fit this code ({e})"
        else:
            torch.set_rng_state(infos["torch_rng"])
            np.random.set_state(infos["numpy_rng"])
            return "restored"
    env.stats.success_ema = infos.get("success_ema", 0.0)
    env.stats.drops_total = infos.get("drops_total", 0)
    env.stats.group_ema.update({g: v for g, v in infos.get("success_ema_by_object", {}).items()
                                if g in env.stats.group_ema})
    print(f"resuming from {ck.name}: every episode restarts, since {why}", file=sys.stderr)
    return "restarted"


def load_policy(run_dir: str | Path, env: TsiglVecEnv, checkpoint: str | Path | None = None):
    """The deterministic policy (TensorDict obs -> actions) of a run's newest (or given) checkpoint."""
    run_dir = Path(run_dir)
    cfg = json.loads((run_dir / "config.json").read_text())
    ppo = ppo_from_dict(cfg["ppo"])
    runner = make_runner(env, ppo)
    ck = Path(checkpoint) if checkpoint else latest_checkpoint(run_dir)
    if ck is None:
        raise FileNotFoundError(f"no model_*.pt checkpoint in {run_dir}")
    _load_checkpoint(ck)  # a clear error for a missing or foreign file
    # the actor alone decides the actions; the critic and optimizer, absent from a policy-only file, do not
    runner.load(str(ck), load_cfg={"actor": True})
    return runner.get_inference_policy()
