"""Skill 1: stable three-finger precision grasp under an external force (paper §4.2.1, Fig. 5).

Two tests on a grasped object, FTODG only (no RL), gravity on, nominal physics:

* **Ramp**: a force on the object's centre rises from 0.1 N at ``ramp_rate`` N/s along each of ±x, ±y,
  ±z until the object *slips*: it moves more than ``slip_mm`` relative to the fingertip frame (the
  centroid of the tips). ``max_force_n`` is the smallest slip force over the six directions (the force
  the grasp withstands from any direction); the per-direction values are reported too.
* **Pulse**: 4.6 N from 0.58 s to 1.25 s, along each direction. We report the peak displacement and
  ``return_error_mm``, the distance from the start position 2 s after the force ends (worst direction).

u_stable alone has no restoring force (its forces sum to zero), so the return to the start comes from
the passive joint springs at the grasp posture, the source the paper names (§4.1.1). The weight
feed-forward term is our addition, off in the paper-faithful configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tsigl.control.ftodg import FTODGConfig
from tsigl.hand.model import NOSLIP_ITERATIONS, PHYSICS_DT, HandConfig, set_step_settings
from tsigl.objects import resolve_objects
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.tasks.controller import ControllerConfig, FTODGController
from tsigl.tasks.config import GRASP_VERSION
from tsigl.tasks.grasps import LAYOUTS, GraspConfig, in_reach, load_or_make_grasps

DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


@dataclass(frozen=True)
class GraspTestConfig:
    """Settings of the Skill 1 tests."""

    f_d: float = 400.0
    """Stable-grasp stiffness, N/m (see :class:`FTODGConfig`). Chosen by a sweep over 200-400 on the
    cuboid: 400 withstands ~8 N, the paper's figure, with torques still inside the motor limits."""
    damping: float = 0.05
    """FTODG joint damping C, N·m·s/rad."""
    joint_stiffness: float = 0.4
    """Passive joint springs at the grasp posture, N·m/rad (the paper's joint stiffness). On the cuboid,
    0.05 left 8 mm of return error after the pulse, 0.25 about 5.2 mm, 0.3 4.7 mm, 0.4 4.1 mm."""
    weight_feedforward: bool = False
    """Our addition (not the paper's): carry the object's weight with J_iᵀ(−m g/|I|)."""
    slip_mm: float = 5.0
    """Slip threshold: object motion relative to the tip centroid, mm."""
    ramp_start_n: float = 0.1
    ramp_rate: float = 2.0
    """Force ramp rate, N/s."""
    ramp_max_n: float = 30.0
    pulse_n: float = 4.6
    pulse_start: float = 0.58
    pulse_end: float = 1.25
    return_after: float = 2.0
    """Seconds after the pulse ends at which the return error is read."""
    settle: float = 0.5
    """Seconds of holding before t = 0, so the grasp reaches its steady state."""
    fingers: tuple[str, ...] = ("th", "ff", "mf")
    hand: HandConfig = field(default_factory=HandConfig)
    """The hand model the grasps are made with (and cached for)."""
    grasp_version: int = GRASP_VERSION
    """The grasp layout the tested grasps come from (TaskConfig.grasp_version)."""
    physics_dt: float = PHYSICS_DT
    """Physics step the tests simulate, s (the tasks' default)."""
    noslip_iterations: int = NOSLIP_ITERATIONS
    """Noslip iterations the tests simulate (the tasks' default; 0: off)."""

    def __post_init__(self) -> None:
        for name in ("f_d", "slip_mm", "ramp_start_n", "ramp_rate", "ramp_max_n", "pulse_n", "return_after"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v}")
        if not 0 <= self.pulse_start < self.pulse_end:
            raise ValueError("need 0 <= pulse_start < pulse_end")
        if self.damping < 0 or self.joint_stiffness < 0:
            raise ValueError("damping and joint_stiffness must be >= 0")
        GraspConfig(fingers=self.fingers, version=self.grasp_version)  # validates both


def _sim(obj: str, cfg: GraspTestConfig, n: int):
    grasps = load_or_make_grasps(obj, cfg.fingers, hand=cfg.hand, version=cfg.grasp_version)
    model = grasps.models(cfg.hand)[0]
    set_step_settings(model, cfg.physics_dt, cfg.noslip_iterations)
    models = [model] * n
    sim = BatchSim(models, SimConfig(n_envs=n, threads=None, joint_stiffness=cfg.joint_stiffness,
                                     randomization=RandomizationConfig(enabled=False)))
    idx = np.arange(n)
    sim.set_state(idx, np.repeat(grasps.qpos[:1], n, axis=0))
    sim.set_spring_reference(idx, np.repeat(grasps.hand_q(sim)[:1], n, axis=0))
    ctrl = FTODGController(sim, ControllerConfig(
        ftodg=FTODGConfig(fingers=cfg.fingers, f_d=cfg.f_d, damping=cfg.damping),
        weight_feedforward=cfg.weight_feedforward, idle_posture=LAYOUTS[cfg.grasp_version].idle_posture))
    sim.control_fn = ctrl
    sim.step(int(cfg.settle / sim.dt))
    return sim


def _steps_per(seconds: float, dt: float) -> int:
    """Physics steps in ``seconds`` (at least one)."""
    return max(1, int(round(seconds / dt)))


def _rel(sim: BatchSim, fingers) -> tuple[np.ndarray, np.ndarray]:
    r = sim.readout(fingers)
    return r.obj_pos - r.tips.mean(axis=1), r.obj_pos


def ramp_test(obj: str, cfg: GraspTestConfig) -> dict:
    """Slip force along each of the six directions (N)."""
    dirs = np.array(list(DIRECTIONS.values()), dtype=float)
    n = len(dirs)
    sim = _sim(obj, cfg, n)
    rel0, _ = _rel(sim, cfg.fingers)
    slip = np.full(n, np.nan)
    t, dt = 0.0, sim.dt
    steps = _steps_per(0.01, sim.dt)  # force updated every 10 ms
    while np.isnan(slip).any():
        f = cfg.ramp_start_n + cfg.ramp_rate * t
        if f > cfg.ramp_max_n:
            break
        sim.set_object_force(dirs * np.where(np.isnan(slip), f, 0.0)[:, None])
        sim.step(steps)
        t += steps * dt
        rel, _ = _rel(sim, cfg.fingers)
        moved = np.linalg.norm(rel - rel0, axis=1) * 1e3 > cfg.slip_mm
        slip[np.isnan(slip) & moved] = f
    sim.close()
    per_dir = {k: (None if np.isnan(v) else round(float(v), 2)) for k, v in zip(DIRECTIONS, slip)}
    finite = np.where(np.isnan(slip), cfg.ramp_max_n, slip)
    return {"max_force_n": round(float(finite.min()), 2), "max_force_best_direction_n": round(float(finite.max()), 2),
            "slip_force_by_direction_n": per_dir, "held_to_ramp_max": bool(np.isnan(slip).any())}


def pulse_test(obj: str, cfg: GraspTestConfig) -> dict:
    """Displacement traces under a 4.6 N pulse along each direction, and the return error."""
    dirs = np.array(list(DIRECTIONS.values()), dtype=float)
    n = len(dirs)
    sim = _sim(obj, cfg, n)
    _, p0 = _rel(sim, cfg.fingers)
    half = load_or_make_grasps(obj, cfg.fingers, hand=cfg.hand, version=cfg.grasp_version).objects[0].half_extents.max()
    held = np.ones(n, dtype=bool)
    steps = _steps_per(0.01, sim.dt)
    n_chunks = int(round((cfg.pulse_end + cfg.return_after) / (steps * sim.dt)))
    times, disp = [], []
    for k in range(n_chunks):
        t = k * steps * sim.dt
        on = cfg.pulse_start <= t < cfg.pulse_end
        sim.set_object_force(dirs * (cfg.pulse_n if on else 0.0))
        sim.step(steps)
        _, p = _rel(sim, cfg.fingers)
        r = sim.readout(cfg.fingers)
        held &= in_reach(r.tips, r.obj_pos, half)
        times.append(t + steps * sim.dt)
        disp.append(np.linalg.norm(p - p0, axis=1) * 1e3)
    sim.close()
    disp = np.array(disp)  # (T, 6) mm
    peak = disp.max(axis=0)
    ret = disp[-1]
    dropped = [k for k, h in zip(DIRECTIONS, held) if not h]
    # a dropped object has no return error to speak of: report the drop, and the figures of the rest
    ok = held if held.any() else np.ones(n, dtype=bool)
    return {
        "pulse_n": cfg.pulse_n,
        "dropped_in_pulse": dropped,
        "peak_displacement_mm": round(float(peak[ok].max()), 2),
        "return_error_mm": None if dropped else round(float(ret.max()), 2),
        "return_error_held_directions_mm": round(float(ret[ok].max()), 2),
        "peak_by_direction_mm": {k: round(float(v), 2) for k, v in zip(DIRECTIONS, peak)},
        "return_error_by_direction_mm": {k: round(float(v), 2) for k, v in zip(DIRECTIONS, ret)},
        "trace": {"t": [round(x, 4) for x in times], "displacement_mm": {k: disp[:, i].round(3).tolist()
                                                                           for i, k in enumerate(DIRECTIONS)}},
    }


def run(objects: str | list[str], cfg: GraspTestConfig = GraspTestConfig(), plot: str | None = None) -> dict:
    """Both tests for each object; optionally plots the pulse displacement traces to ``plot`` (PNG)."""
    names = resolve_objects(objects)
    out = {}
    for name in names:
        res = ramp_test(name, cfg)
        res.update(pulse_test(name, cfg))
        out[name] = res
    if plot:
        from tsigl.viz.plots import plot_pulse_traces

        plot_pulse_traces(out, cfg, plot)
    return out
