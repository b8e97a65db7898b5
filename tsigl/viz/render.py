"""Videos: one environment of a task, run by a trained policy or by fixed FTODG gains, rendered to MP4.

``render(out, run=..., object_name=...)`` or ``render(out, policy="ftodg", task=..., object_name=...)``
builds the task with one env holding ``object_name`` (the run's task and method, as
:func:`tsigl.rl.evaluate.evaluate` does), runs the policy deterministically, and renders env 0
offscreen (``mujoco.Renderer``; set ``MUJOCO_GL=egl`` without a display) at ``fps`` frames per second
of *simulated* time into an H.264 MP4 (imageio + imageio-ffmpeg). Episodes restart on a drop, a
time-out or ``max_successes`` as in training, so a clip may jump back to the initial grasp.

Frames are taken between physics steps: the task's FTODG hook (``sim.control_fn``) is wrapped, so
frame ``k`` shows the state at the first physics step at or after ``k / fps`` s (the control period
is 50 ms, longer than a 30 fps frame, and the physics step is 2 ms, so a frame is at most 2 ms late).

What is drawn:

- **Camera**: fixed for the whole clip, a free camera looking at the object's centre at the first
  reset (:data:`CAMERA`: azimuth 160°, elevation −50°, 15 cm away), i.e. from the world +x side of the
  hand and above its upward-facing palm. The thumb opposes the fingers along world y, which runs
  across the image: the thumb and the fingertips show on either side of the object (views along y
  hide one of them behind it) and the palm and wrist extend to the side.
- **Goal**: the scene's ``goal`` mocap body holds a translucent (alpha 0.25, light blue) copy of the object,
  posed in the rendered MjData copy only. Skills 1-2 (goal X_d on the virtual frame X_VF, which lies
  inside the object): the object translated so that its current X_VF point sits at X_d, i.e. at the
  current object pose shifted by ``X_d − X_VF``; the copy merges with the object as the error closes.
  Skill 3: at the object's position with the goal orientation ``R_d``.
- **Forces** (``forces=True``): one arrow per grasping finger, from its tip site along the Cartesian
  fingertip force that FTODG commands at that physics step, ``f_i = f_d (X_VF − X_i) + diag(P_i) e_pos
  + F_n,i + F_t,i`` (so that ``u_i = J_iᵀ f_i − C q̇_i``; the joint damping has no tip force and is left
  out), :data:`FORCE_SCALE` m per N. These are the controller's commands with the CBF-filtered gains,
  not measured contact forces: the motor limits and the contact dynamics make the real forces differ.
  The arrows point into the object, and the thumb's runs along the thumb, so they are drawn as an
  overlay: besides being scene geoms (depth-tested) they are rendered alone by a second renderer with
  the same camera and pasted over the frame, so they stay visible through the object and the fingers.
"""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch

from tsigl.control.ftodg import orientation_tip_forces, position_tip_forces
from tsigl.hand import constants as C
from tsigl.objects import is_object_file, resolve_objects
from tsigl.rotations import mat_to_quat
from tsigl.tasks.base import FTODG_BASELINE_ACTION
from tsigl.tasks.registry import default_config, make_task, task_config

POLICIES: tuple[str, ...] = ("trained", "ftodg")

#: Free camera (azimuth deg, elevation deg, distance m) around the object's centre at the first reset:
#: on the world +x side of the hand looking along −x (20° off it), 50° above the upward-facing palm.
CAMERA: tuple[float, float, float] = (160.0, -50.0, 0.15)
#: Length of a force arrow per newton of commanded fingertip force, m/N (10 N -> 2.5 cm).
FORCE_SCALE: float = 0.0025
#: Width of the force arrows, m.
FORCE_WIDTH: float = 0.002
#: Colours (RGBA) of the translucent goal copy of the object and of the force arrows.
GOAL_RGBA: tuple[float, float, float, float] = (0.3, 0.7, 1.0, 0.25)
FORCE_RGBA: tuple[float, float, float, float] = (0.9, 0.1, 0.9, 1.0)


def _check_positive(name: str, value: float, integer: bool = False) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and value > 0 and (not integer or float(value).is_integer())
    if not ok:
        kind = "a positive integer" if integer else "> 0"
        raise ValueError(f"{name} must be {kind}, got {value!r}")


def _check_out(out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"output must be an .mp4 file, got {str(out)!r}")
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"cannot create output folder {str(parent)!r}: {e.strerror}") from None
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {str(parent)!r} is not writable")
    if out.is_dir():
        raise ValueError(f"output {str(out)!r} is a folder, not a file")
    return out


def _resolve(run: str | Path | None, policy: str, task: str | None) -> tuple[str, str, Path | None]:
    """(task name, method, checkpoint or None) after checking the run / policy / task combination."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; valid policies: {', '.join(POLICIES)}")
    if policy == "ftodg" and run is not None:
        raise ValueError("policy 'ftodg' runs fixed gains; do not pass a run with it")
    if policy == "trained" and run is None:
        raise ValueError("policy 'trained' needs a run folder (or use policy 'ftodg' with a task)")
    method, ck = "tsigl", None
    if run is not None:
        from tsigl.rl.train import latest_checkpoint

        run = Path(run)
        cfg_path = run / "config.json"
        if not cfg_path.is_file():
            raise FileNotFoundError(f"no trained run at {str(run)!r} (config.json missing)")
        cfg = json.loads(cfg_path.read_text())
        task = task or cfg["task"]
        method = cfg["method"]
        ck = latest_checkpoint(run)
        if ck is None:
            raise FileNotFoundError(f"no model_*.pt checkpoint in {str(run)!r}")
    if not task:
        raise ValueError("policy 'ftodg' needs a task name")
    default_config(task)  # unknown names raise, listing the valid ones
    return task, method, ck


def _one_object(name: str) -> str:
    names = resolve_objects(name)  # unknown names raise, listing the valid ones
    # an object file resolves to its absolute path; a group ("eval") or a list is more than one object
    if len(names) != 1 or (names[0] != name and not is_object_file(name)):
        raise ValueError(f"render takes one object name or object file, got {name!r}")
    return names[0]


def tip_forces(task) -> np.ndarray:
    """Commanded Cartesian fingertip forces (N, F, 3) in N of the task's latest FTODG evaluation.

    ``f_stable + diag(P) e_pos + F_n + F_t`` from ``task.controller.last`` and the gains it ran with.
    """
    c = task.controller
    res = c.last
    if res is None:
        raise ValueError("the controller has not run yet: no commanded tip forces")
    t = res.terms
    f = t.f_stable.copy()
    if c.P is not None and t.e_pos is not None:
        f += position_tip_forces(np.asarray(c.P, dtype=float), t.e_pos)
    if c.O_n is not None and t.omega is not None:
        f_n, f_t = orientation_tip_forces(c.O_n, c.O_t, t.l_n, t.l_t, t.omega_n, t.omega_t)
        f += f_n + f_t
    return f


#: Fraction of an arrow geom's ``size[2]`` (what ``mjv_connector`` sets to the from-to distance) that
#: MuJoCo's renderer draws: its arrow mesh spans z in [0, size[2] / 2] (measured, and its source says
#: so). :func:`add_arrow` doubles the length to compensate; tests/viz checks it in pixels.
ARROW_DRAWN_FRACTION: float = 0.5


def add_geom(scn: mujoco.MjvScene) -> mujoco.MjvGeom:
    """The next free geom of ``scn`` (its count incremented); a full scene raises ValueError."""
    if scn.ngeom >= scn.maxgeom:
        raise ValueError(f"the render scene is full ({scn.maxgeom} geoms)")
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return g


def add_arrow(scn: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, width: float, rgba) -> None:
    """Append an arrow drawn from ``start`` to ``end`` (head at ``end``), world frame, m."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    g = add_geom(scn)
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, width, start,
                         start + (end - start) / ARROW_DRAWN_FRACTION)


class Scene:
    """Renders env 0 of a task: the translucent goal copy, optional force arrows, a fixed camera.

    ``frame()`` renders the current state; call it between physics steps (after the controller has
    run, for the force arrows). ``renderer.scene`` keeps the last frame's geoms, for tests.
    """

    def __init__(self, task, width: int, height: int, forces: bool = False, goal: bool = True):
        self.task, self.forces, self.goal = task, forces, goal
        sim = task.sim
        # a render-only copy: visual edits (colours, offscreen buffer size) never reach the physics
        self.model = m = copy.deepcopy(sim.models[0])
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
        self.goal_body = m.body(C.GOAL_BODY).id
        self.mocap_id = int(m.body_mocapid[self.goal_body])
        self.goal_geoms = np.flatnonzero(m.geom_bodyid == self.goal_body)
        # the catalog's marker is green, like the skybox of the Shadow Hand scene; blue stands out
        m.geom_rgba[self.goal_geoms] = GOAL_RGBA
        if not goal:
            m.geom_rgba[self.goal_geoms, 3] = 0.0
        self.renderer = mujoco.Renderer(m, height, width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation, self.camera.distance = CAMERA
        self.camera.lookat[:] = sim.readout(task.fingers).obj_pos[0]
        self.data: mujoco.MjData | None = None
        self._overlay = self._blank = None
        if forces:
            # the overlay pass renders the arrows alone; pixels that differ from the empty view (the
            # skybox, the same for every frame with this fixed camera) are the arrows
            self._overlay = mujoco.Renderer(m, height, width)
            self._blank = self._render_alone([])

    def _render_alone(self, arrows: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        ov = self._overlay
        ov.update_scene(self.data if self.data is not None else self.task.sim.data(0), self.camera)
        ov.scene.ngeom = 0
        for start, end in arrows:
            add_arrow(ov.scene, start, end, FORCE_WIDTH, FORCE_RGBA)
        return ov.render()

    def goal_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and quaternion (4,) of the goal copy of the object in env 0 (see module doc)."""
        task = self.task
        r = task.sim.readout(task.fingers)
        if task.config.skill == "reorient":
            return r.obj_pos[0].copy(), mat_to_quat(task.R_d[0])
        x_vf = self._x_vf()
        return r.obj_pos[0] + (task.x_d[0] - x_vf), r.obj_quat[0].copy()

    def _x_vf(self) -> np.ndarray:
        task = self.task
        w = task.config.ftodg.f_d_array
        tips = task.sim.readout(task.fingers).tips[0]
        return (w / w.sum()) @ tips

    def frame(self) -> np.ndarray:
        """The current state of env 0 as an (height, width, 3) uint8 image."""
        task, m = self.task, self.model
        d = task.sim.data(0)
        if self.goal:
            pos, quat = self.goal_pose()
            d.mocap_pos[self.mocap_id] = pos
            d.mocap_quat[self.mocap_id] = quat
            # mocap poses reach the geoms' world poses only through forward kinematics
            mujoco.mj_kinematics(m, d)
        self.data = d
        self.renderer.update_scene(d, self.camera)
        scn = self.renderer.scene
        arrows = []
        if self.forces:
            tips = task.sim.readout(task.fingers).tips[0]
            arrows = [(tip, tip + FORCE_SCALE * f) for tip, f in zip(tips, tip_forces(task)[0])]
            for start, end in arrows:
                add_arrow(scn, start, end, FORCE_WIDTH, FORCE_RGBA)
        img = self.renderer.render()
        if arrows:
            alone = self._render_alone(arrows)
            mask = (alone != self._blank).any(-1)
            img[mask] = alone[mask]
        return img

    def close(self) -> None:
        self.renderer.close()
        if self._overlay is not None:
            self._overlay.close()


def render(out: str | Path, run: str | Path | None = None, policy: str | None = None, task: str | None = None,
           object_name: str = "tuna_can", seconds: float = 10.0, fps: float = 30.0, width: int = 640,
           height: int = 480, forces: bool = False, seed: int = 1000, progress: bool = True,
           **task_overrides: Any) -> dict[str, Any]:
    """Render ``seconds`` of simulated time of one env to the MP4 ``out``; returns its description.

    ``policy`` defaults to "trained" with a ``run`` and to "ftodg" without. Returns a dict with
    ``path``, ``frames`` (= round(seconds × fps)), ``width``, ``height``, ``fps``, ``seconds``,
    ``task``, ``policy``, ``object``.
    """
    policy = policy or ("trained" if run is not None else "ftodg")
    _check_positive("seconds", seconds)
    _check_positive("fps", fps)
    _check_positive("width", width, integer=True)
    _check_positive("height", height, integer=True)
    width, height = int(width), int(height)
    # H.264 in yuv420p (the format players accept) stores chroma at half resolution: sizes must be even
    if width % 2 or height % 2:
        raise ValueError(f"width and height must be even for H.264, got {width}x{height}")
    n_frames = round(seconds * fps)
    if n_frames < 1:
        raise ValueError(f"{seconds} s at {fps} fps gives no frame")
    task_name, method, ck = _resolve(run, policy, task)
    object_name = _one_object(object_name)
    out = _check_out(out)

    import imageio.v2 as imageio
    from tqdm import tqdm

    from tsigl.rl.vecenv import TsiglVecEnv

    inherited = {}
    if run is not None:  # the task the policy learnt (a wider gain range, say), unless the caller sets those fields
        from tsigl.rl.train import trained_task_settings

        run_cfg = json.loads((Path(run) / "config.json").read_text())
        inherited = trained_task_settings(run_cfg, task_name, run_cfg["method"])
    overrides = {"threads": 1, **inherited, **task_overrides}
    from tsigl.tasks.base import END_TO_END_METHODS

    if forces and method in END_TO_END_METHODS:
        raise ValueError(f"--forces draws FTODG's commanded tip forces; method {method!r} has no FTODG")
    tcfg = task_config(task_name, method=method, n_envs=1, seed=seed, objects=(object_name,), **overrides)
    env = TsiglVecEnv(make_task(task_name, config=tcfg))
    scene = writer = bar = None
    done = False
    try:
        pol = None
        if ck is not None:
            from tsigl.rl.train import load_policy

            pol = load_policy(run, env, checkpoint=ck)
        t = env.task
        scene = Scene(t, width, height, forces=forces)
        writer = imageio.get_writer(str(out), format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=1, ffmpeg_log_level="error")
        bar = tqdm(total=n_frames, unit="frame", disable=not progress, dynamic_ncols=True)
        dt = t.sim.dt
        state = {"calls": 0, "frames": 0}
        controller = t.sim.control_fn

        def hook(sim):
            # The controller runs first, so the force arrows show the command of this very physics step.
            ctrl = controller(sim)
            k = state["frames"]
            # physics steps since the start (sim time restarts at episode resets, this clock does not);
            # above the physics rate (500 fps) a state fills several frames
            img = None
            while k < n_frames and state["calls"] * dt >= k / fps - 1e-9:
                img = scene.frame() if img is None else img
                writer.append_data(img)
                k += 1
                bar.update(1)
            state["frames"] = k
            state["calls"] += 1
            return ctrl

        t.sim.control_fn = hook
        obs = env.get_observations()
        while state["frames"] < n_frames:
            with torch.inference_mode():
                a = torch.full((1, env.num_actions), FTODG_BASELINE_ACTION) if pol is None else pol(obs)
            obs, _, _, _ = env.step(a)
        done = True
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
        if scene is not None:
            scene.close()
        env.close()
        if not done:
            out.unlink(missing_ok=True)  # no half-written video left behind
    return {"path": str(out), "frames": n_frames, "width": width, "height": height, "fps": fps,
            "seconds": seconds, "task": task_name, "policy": policy, "object": object_name}


__all__ = ["CAMERA", "FORCE_SCALE", "POLICIES", "Scene", "add_arrow", "render", "tip_forces"]
