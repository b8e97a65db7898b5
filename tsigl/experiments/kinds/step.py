"""The "step" kind (step-response): one fixed orientation step on the tuna can, trained TSIGL vs FTODG.

:func:`step_response` runs the skill-3 task with one goal rotation relative to the object's pose at reset,
re-applied unchanged at every success, and returns every env's orientation error; each response
(:class:`~tsigl.experiments.plan.StepJob`) is cached in ``data/step/`` with its settings.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from tsigl.experiments import paper
from tsigl.experiments.catalog import DEPLOY_TASKS, METHOD_LABELS, ExperimentConfig, _task_overrides
from tsigl.experiments.files import _jsonable, _write_csv, _write_json
from tsigl.experiments.kinds.deploy import _eval_settings
from tsigl.experiments.kinds.training import _curves
from tsigl.experiments.plan import Plan, StepJob
from tsigl.experiments.tables import _budget_notes, _fmt
from tsigl.rotations import axis_angle_to_mat


def _step_settings(st: StepJob, cfg: ExperimentConfig) -> dict[str, Any]:
    s = _eval_settings(st, cfg)
    s.update(objects=["tuna_can"], envs=cfg.step_envs, axis=list(cfg.step_axis), angle=cfg.step_angle,
             time=cfg.step_time, max_steps=None)
    return s


def _step_cached(st: StepJob, cfg: ExperimentConfig) -> bool:
    f = st.file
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
    t = np.arange(len(E)) * tcfg.physics.control_dt
    return {"t": t.tolist(), "error": E.T.tolist(), "delta": tcfg.goals.delta, "dropped": int((~alive).sum()),
            "method": method}


def _run_step(st: StepJob, cfg: ExperimentConfig) -> bool:
    if _step_cached(st, cfg):
        return False
    s = _step_settings(st, cfg)
    t0 = time.time()
    res = step_response(s["run"], st.policy, cfg)
    _write_json(st.file, {"settings": s, "result": res, "wall_s": time.time() - t0})
    return True


def _summarize_step(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_step_response, plot_training_comparison

    cfg = p.config
    series, rows, head, results, csv_cols = {}, [], [], {}, {}
    for k, st in enumerate(p.steps):
        res = json.loads(st.file.read_text())["result"]
        E = np.array(res["error"], dtype=float)  # (N, T)
        t = np.array(res["t"])
        label = "FTODG (fixed gains)" if st.run is None else f"TSIGL ({st.run.key})"
        style = "ftodg" if st.run is None else ("tsigl" if k == 1 else None)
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
    delta = json.loads(p.steps[0].file.read_text())["result"]["delta"]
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
    data = ["data/step_response.csv"] + [f"data/step/{st.file.name}" for st in p.steps]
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
