"""Batched skill tasks: N grasped objects, goals, success/drop/time-out logic, observations and rewards.

One control step (DESIGN.md's data flow)::

    a ∈ [-1,1]^d ─► action DelayLine (latency + noise) ─► moving average ─► scale to K_RL ∈ [0, K_max]
      ─► CBF filter (tsigl) ─► FTODG gains, held for ``substeps`` physics steps ─► readout ─► obs, reward, done

Every array has the environment as its leading axis; per-env Python runs only in resets.

Episode logic (the paper's, with the per-goal timer of Isaac Lab's in-hand env): a goal counts as reached
when the error stays within δ for ``hold_time``
(:class:`SuccessTracker`), then a new goal is drawn and the per-goal timer ``goal_time`` restarts. An
episode ends at ``max_successes`` consecutive successes (terminated), at a drop (terminated) or when a
goal's timer runs out (truncated, a time-out: PPO bootstraps it).

Drop: the object is out of reach of a finger, i.e. some fingertip is farther than the object's largest
half extent plus ``drop_margin`` (2 cm) from the object's centre.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tsigl.control.cbf import DEFAULT_K_MAX, CBFConfig, CBFFilter, grasp_force_rows, split_reorient_gains
from tsigl.control.cbf_contact import ContactCBFFilter, ContactRowsConfig
from tsigl.control.ftodg import FTODGConfig, ftodg_terms
from tsigl.hand import constants as C
from tsigl.hand.model import NOSLIP_ITERATIONS, PHYSICS_DT, set_step_settings
from tsigl.rotations import axis_angle_to_mat
from tsigl.objects import EVALUATION_OBJECTS, TRAINING_OBJECTS, resolve_objects
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.sim.noise import DelayLine
from tsigl.tasks.controller import ControllerConfig, FTODGController
from tsigl.tasks.grasps import GRASP_CENTRE, load_or_make_grasps

SKILLS: tuple[str, ...] = ("grasp", "reposition", "reorient")

#: r_drop of soft1 and soft3 (soft2 triples it); unpublished, our choice. A drop must cost more than giving up
#: a goal: skill 2's largest goal error (8 + 8 + 4 mm) pays -50 × 0.02 = -1 per step, -80 over a 4 s goal, and
#: skill 3's (0.3 rad) about -0.85 per step, so at -100 ending an episode by a drop never beats a time-out.
SOFT_R_DROP: float = -100.0
#: band_penalty of the soft methods, per N of predicted grasp force outside [f_min, f_max], per step; our choice.
#: It is of the order of the goal-error terms (measured at random gains: about -0.2 per step in skill 2, -0.8 in
#: skill 3), so that 1 N out of the band weighs like a large goal error; excursions measured at K_max were
#: 0.1-1 N (skill 3) and up to 13 N (skill 2).
SOFT_BAND_PENALTY: float = 1.0
#: r_drop of the end-to-end methods: the fall penalty of Isaac Lab's OpenAI-style Shadow Hand config (-50),
#: whose 50-success cap, randomization and noise our skill-3 tasks share.
E2E_R_DROP: float = -50.0
#: friction_mu of the "tsigl-friction" method (our addition): the 4-face pyramid of 0.5 lies inside a cone of
#: √2 × 0.5 = 0.71, under the tips' randomized friction 1.0 ± 0.1 down to 3σ.
FRICTION_MU: float = 0.5
#: What "tsigl-safe" sets (docs/findings/safe-filter.md has the measurements): the contact rows of
#: :mod:`tsigl.control.cbf_contact` with μ = 0.6 (8 faces: inside a cone of 0.65, under the tips' lowest
#: randomized friction 0.7 at 3σ) and a 1 N normal floor, and the VF target ramped to a new goal at 4 cm/s
#: (2 mm per control step). A model margin and filtering at every physics step were measured not to help.
SAFE_CONTACT: dict[str, Any] = {"contact_mu": 0.6, "contact_faces": 8, "contact_floor": 1.0, "contact_margin": 0.0,
                                "goal_ramp_speed": 0.04}

#: Method name -> the TaskConfig fields it sets (the paper's skill-2 ablation and end-to-end baselines, and
#: ours). PPO settings that a method implies
#: (soft3's higher γ) are in :data:`tsigl.rl.train.METHOD_PPO`; the end-to-end task is :mod:`tsigl.tasks.e2e`.
METHODS: dict[str, dict[str, Any]] = {
    "tsigl": {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, "friction_mu": None},
    # our addition, not the paper's: TSIGL whose CBF also keeps each commanded tip force in a friction pyramid
    "tsigl-friction": {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, "friction_mu": FRICTION_MU},
    # ours: TSIGL whose CBF also keeps every commanded tip force inside the friction cone, and above a normal
    # force, about the contact normal the fingertips measure (docs/findings/safe-filter.md)
    "tsigl-safe": {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, **SAFE_CONTACT},
    # soft1: the CBF replaced by a penalty on the force-band violation, and a drop penalty
    "soft1": {"use_cbf": False, "r_drop": SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
    # soft2: soft1 with r_drop three times larger
    "soft2": {"use_cbf": False, "r_drop": 3 * SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
    # soft3: soft1 with a higher discount γ (a PPO setting: tsigl.rl.train.METHOD_PPO)
    "soft3": {"use_cbf": False, "r_drop": SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
    # end-to-end: joint-position targets through a PD, no FTODG, no CBF; e2e-nograv with zero gravity
    "e2e": {"use_cbf": False, "r_drop": E2E_R_DROP, "band_penalty": 0.0},
    "e2e-nograv": {"use_cbf": False, "r_drop": E2E_R_DROP, "band_penalty": 0.0},
}
for _fields in METHODS.values():  # only our tsigl variants turn the friction/contact rows and the physics rate on
    _fields.setdefault("friction_mu", None)
    _fields.setdefault("contact_mu", None)
    _fields.setdefault("cbf_rate", "control")
#: Methods whose policy outputs joint-position targets for all hand joints (:mod:`tsigl.tasks.e2e`).
END_TO_END_METHODS: tuple[str, ...] = ("e2e", "e2e-nograv")
#: Skills each method fits: the soft methods need RL gains, the end-to-end ones the reorientation goal.
#: "tsigl" also fits skill 1 (FTODG with no gains, for evaluation and rendering); training needs gains.
METHOD_SKILLS: dict[str, tuple[str, ...]] = {
    "tsigl": SKILLS,
    "tsigl-friction": ("reposition", "reorient"),
    "tsigl-safe": ("reposition", "reorient"),
    **{m: ("reposition", "reorient") for m in ("soft1", "soft2", "soft3")},
    **{m: ("reorient",) for m in END_TO_END_METHODS},
}

#: Fixed gains of the "ftodg" baseline policy: action 0 = mid-range gains K_max / 2.
FTODG_BASELINE_ACTION: float = 0.0


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle (N,) rad of the rotation between (N, 3, 3) matrices ``R_a`` and ``R_b``."""
    tr = np.einsum("nij,nij->n", R_a, R_b)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


@dataclass(frozen=True)
class TaskConfig:
    """One skill task over N environments. Defaults: skill 2 (VF reposition). Use ``dataclasses.replace``."""

    skill: str = "reposition"
    """"grasp" (skill 1, hold still, no RL gains), "reposition" (skill 2) or "reorient" (skill 3)."""
    fingers: tuple[str, ...] = ("th", "ff", "mf")
    """Fingers in the grasp: (th, ff, mf) for skills 1-2, (th, ff, mf, rf) for skill 3."""
    n_envs: int = 96
    """Number of parallel environments."""
    seed: int = 0
    """Seed of goals, grasp assignment, physics randomization, noise and latency."""
    threads: int | None = None
    """Simulator worker threads; None = every core."""
    physics_dt: float = PHYSICS_DT
    """Physics step, s (written into every model's ``opt.timestep``). 2.5 ms; the runs shipped before
    2026-12-17 simulated 2 ms (:data:`tsigl.hand.model.PHYSICS_DT` says what was measured)."""
    noslip_iterations: int = NOSLIP_ITERATIONS
    """MuJoCo noslip post-solver iterations, written into every model's ``opt.noslip_iterations``; 0 (off)
    by default. Noslip removes the residual tangential creep of soft contacts at about 40 % of the cost of
    a physics step on the grasp scenes; the joint springs and impratio 100 hold the grasps without it. The
    runs shipped before 2026-12-17 had the hand model's 10."""
    control_dt: float = 0.05
    """Control period, s (20 Hz); must be an integer multiple of ``physics_dt``."""
    delta: float = 0.0025
    """Success tolerance δ: m on ‖X_d − X_VF‖ (skills 1-2) or rad on the object's rotation error (3)."""
    goal_time: float = 4.0
    """T, time allowed per goal, s (the timer restarts at every success)."""
    hold_time: float = 1.5
    """Time the error must stay within δ for a success, s."""
    max_successes: int = 50
    """Consecutive successes that end an episode (terminated)."""
    goal_pos_range: tuple[float, float, float] = (0.004, 0.004, 0.002)
    """Half-widths of the uniform goal offset of X_d from the X_VF at reset, m (x, y in the VF plane, z
    along the palm normal); unpublished, our choice. The consecutive-success count is about q / (1 − q) for
    a per-goal success rate q, so the range must lie where the grasp reaches goals nearly always. Measured
    with fixed-gain FTODG on the training objects (``tsigl eval --policy ftodg --task skill2-reposition
    --objects train --envs 32 --max-steps 400 --ftodg-action A --json``, ``goal_success_rate``), mid gains
    (A = 0) / K_max (A = 1), with ``--set goal_pos_range=...``: (8, 8, 4) mm 71 % / 84 % (the rest stall
    ~2.5 mm short, mostly along y and z: the fingers' reach, not the joint springs or the CBF); (5, 5, 2.5)
    mm 90 % / 96 %; (4, 4, 2) mm 95 % / 99 %. At (4, 4, 2) mm the fixed mid gains give about q/(1-q) = 20
    consecutive successes, as the paper's FTODG baseline (14-20), and K_max more than 50, so the range
    leaves room for learned gains."""
    goal_rot_max: float = 0.3
    """Largest goal rotation from the object's orientation at reset, rad, about a uniform random axis
    (angle uniform in [0, goal_rot_max]). The skill-3 presets set 0.12, calibrated with fixed-gain FTODG on
    the training objects (``tsigl eval --policy ftodg --task skill3-reorient --objects train --envs 16
    --max-steps 400 --ftodg-action A --set goal_rot_max=R --json``, ``goal_success_rate``), mid gains
    (A = 0) / K_max (A = 1), with the skill-3 springs of 0.1: 0.12 rad 95 % / 99 %, 0.15 rad 88 % / 96 %
    (no drops in either). At 0.3 rad (this default, used before) with the springs at 0.25 and the grasps
    of before (thumb on its joint limits) it was about 30 % / 40 %: goals past 0.15 rad were almost never
    reached."""
    drop_margin: float = 0.02
    """A drop: some tip farther than (object's largest half extent + this) from the object centre, m."""
    f_d: float = 400.0
    """FTODG stable-grasp stiffness f_d, N/m."""
    damping: float = 0.05
    """FTODG joint damping C, N·m·s/rad."""
    joint_stiffness: float = 0.25
    """Passive joint springs, N·m/rad, with rest posture = the grasp's hand posture at every reset. The
    skill-3 presets set 0.1 (on the same goals, K_max reached 59 % of goals up to 0.3 rad at 0.25, 72 % at
    0.1 and 76 % at 0: the springs resist tilting the object)."""
    k_max: float | None = None
    """K_max of every gain (N/m for P, N for O); None = 2000 N/m for reposition, 10 N for reorient.
    Measured (8 envs, no CBF, all gains at K_max for 3 s): P = 300 N/m closed ~40 % of a 1 cm goal
    error, 1000 N/m ~70 %, 3000 N/m ~75 % with drops; O = 5-15 N reached 0.1 rad on some goals only."""
    action_filter: float = 0.5
    """Weight α of the new action in the moving average a_f ← α a + (1 − α) a_f (1 = no filter)."""
    method: str = "tsigl"
    """Training method, one of :data:`METHODS`; sets ``use_cbf``, ``r_drop``, ``band_penalty``, ``friction_mu``
    and ``cbf_rate``."""
    use_cbf: bool = True
    """Filter the gains with the CBF QP (16)."""
    f_min: float = 4.0
    """CBF lower projected grasp force, N. Measured stable grasp at f_d = 400: 7-16 N per finger."""
    f_max: float = 25.0
    """CBF upper projected grasp force, N."""
    r_drop: float = 0.0
    """Reward at a drop (0 for TSIGL; negative for the soft baselines)."""
    band_penalty: float = 0.0
    """Soft-constraint penalty per N of predicted force outside [f_min, f_max] (0 for TSIGL)."""
    cbf_rate: str = "control"
    """When the CBF filters the gains: "control" (the paper: once per control step, right after the policy)
    or "physics" (our addition: also at every physics step, for the state of that step, so the band and
    friction rows hold between policy steps too; the policy's gains K_RL stay fixed over the period)."""
    friction_mu: float | None = None
    """Our addition: the CBF's friction-pyramid coefficient (:class:`tsigl.control.cbf.CBFConfig`), None = off
    (the paper's filter). Set by the "tsigl-friction" method."""
    contact_mu: float | None = None
    """Our addition: the friction coefficient of the CBF's rows about the contact normal the fingertips
    measure (:class:`tsigl.control.cbf_contact.ContactRowsConfig`), None = off. Set by "tsigl-safe"."""
    contact_faces: int = 8
    """Friction rows per finger of the contact rows (a regular polygon inside the cone)."""
    contact_floor: float = 1.0
    """Lowest commanded force along the measured contact normal, N (contact rows)."""
    contact_margin: float = 0.0
    """Margin Δ of the contact rows for the static force model's error, N."""
    goal_ramp_speed: float = 0.0
    """Our addition, skill 2 only (0 = off, the paper's goal step): the controller's VF target moves to a
    new goal at this speed, m/s, one move per control step, instead of jumping to it; the goal, the
    error in the observation and the success test stay the task's. The filter sees the moving target."""
    objects: str | tuple[str, ...] = "train"
    """Objects of the envs: "train" (cube, cuboid, cylinder, cone), "eval" or names."""
    randomize: bool = True
    """Physics randomization at every reset (friction, joint properties, object mass)."""
    obs_noise_std: float = 0.01
    """Gaussian noise on the (scaled, ~unit-range) observations."""
    obs_latency_max: int = 1
    """Largest observation latency, control steps (each env draws one in [0, max] at reset)."""
    action_noise_std: float = 0.02
    """Gaussian noise on the actions, in action units ([-1, 1])."""
    action_latency_max: int = 1
    """Largest action latency, control steps."""
    rew_pos_error: float = -50.0
    """λ_k for k = x, y, z, per m of |e_k| (skills 1-2)."""
    rew_rot_error: float = -2.0
    """λ_k for k = n, t, per rad of error (skill 3)."""
    rew_maintain: float = 0.1
    """r_maintain,k per step while |e_k| ≤ δ (per component)."""
    rew_success: float = 25.0
    """Bonus at each success."""

    def __post_init__(self) -> None:
        if self.skill not in SKILLS:
            raise ValueError(f"unknown skill {self.skill!r}; valid skills: {', '.join(SKILLS)}")
        object.__setattr__(self, "fingers", C.check_fingers(tuple(self.fingers)))
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; valid methods: {', '.join(METHODS)}")
        if not isinstance(self.n_envs, int) or self.n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {self.n_envs}")
        for name in ("physics_dt", "control_dt", "delta", "goal_time", "hold_time", "f_d", "drop_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_dt {self.control_dt} s must be an integer multiple of physics_dt "
                             f"{self.physics_dt} s")
        if self.hold_time > self.goal_time:
            raise ValueError(f"hold_time {self.hold_time} s exceeds goal_time {self.goal_time} s")
        if not isinstance(self.max_successes, int) or self.max_successes < 1:
            raise ValueError(f"max_successes must be a positive integer, got {self.max_successes}")
        object.__setattr__(self, "goal_pos_range", tuple(float(v) for v in self.goal_pos_range))
        if len(self.goal_pos_range) != 3 or min(self.goal_pos_range) < 0:
            raise ValueError(f"goal_pos_range must be 3 values >= 0, got {self.goal_pos_range}")
        for name in ("goal_rot_max", "damping", "joint_stiffness", "obs_noise_std", "action_noise_std",
                     "goal_ramp_speed"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.friction_mu is not None and not (isinstance(self.friction_mu, (int, float))
                                                 and math.isfinite(self.friction_mu) and self.friction_mu > 0):
            raise ValueError(f"friction_mu must be > 0 or None, got {self.friction_mu!r}")
        if self.cbf_rate not in ("control", "physics"):
            raise ValueError(f"cbf_rate must be 'control' or 'physics', got {self.cbf_rate!r}")
        if self.cbf_rate == "physics" and not self.use_cbf:
            raise ValueError("cbf_rate='physics' needs use_cbf=True")
        if self.friction_mu is not None and not self.use_cbf:
            raise ValueError("friction_mu needs use_cbf=True: the friction rows are part of the CBF filter")
        if self.contact_mu is not None:
            if not self.use_cbf:
                raise ValueError("contact_mu needs use_cbf=True: the contact rows are part of the CBF filter")
            if self.friction_mu is not None:
                raise ValueError("set friction_mu or contact_mu, not both: both are friction rows of the CBF")
            _ = self.contact_rows  # validates mu, faces, floor and margin
        if self.k_max is not None and not self.k_max > 0:
            raise ValueError(f"k_max must be > 0, got {self.k_max}")
        if not 0 < self.action_filter <= 1:
            raise ValueError(f"action_filter must lie in (0, 1], got {self.action_filter}")
        if not 0 <= self.f_min < self.f_max:
            raise ValueError(f"need 0 <= f_min < f_max, got {self.f_min}, {self.f_max}")
        for name in ("obs_latency_max", "action_latency_max", "noslip_iterations"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be an integer >= 0")
        if self.skill == "reorient" and len(self.fingers) < 4:
            raise ValueError("skill 'reorient' uses four fingers (th, ff, mf, rf)")
        if isinstance(self.objects, list):
            object.__setattr__(self, "objects", tuple(self.objects))
        resolve_objects(self.objects)  # validates

    # ---- derived -------------------------------------------------------------------------------
    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def hold_steps(self) -> int:
        return int(round(self.hold_time / self.control_dt))

    @property
    def goal_steps(self) -> int:
        return int(round(self.goal_time / self.control_dt))

    @property
    def object_names(self) -> tuple[str, ...]:
        return resolve_objects(self.objects)

    @property
    def gains_per_finger(self) -> int:
        return {"grasp": 0, "reposition": 3, "reorient": 6}[self.skill]

    @property
    def num_actions(self) -> int:
        """Action dimension: the RL gains, or one joint target per hand joint for the end-to-end methods;
        skill 1 has one dummy action (ignored) so RL libraries accept it."""
        if self.method in END_TO_END_METHODS:
            return len(C.HAND_JOINTS)
        return max(1, self.gains_per_finger * len(self.fingers))

    @property
    def k_upper(self) -> float:
        if self.k_max is not None:
            return float(self.k_max)
        return 0.0 if self.skill == "grasp" else DEFAULT_K_MAX[self.skill]

    @property
    def ftodg(self) -> FTODGConfig:
        return FTODGConfig(fingers=self.fingers, f_d=self.f_d, damping=self.damping,
                           sense_object_orientation=self.skill == "reorient")

    @property
    def contact_rows(self) -> ContactRowsConfig | None:
        """The CBF's rows about the measured contact normal, or None (off)."""
        if self.contact_mu is None:
            return None
        return ContactRowsConfig(mu=self.contact_mu, faces=self.contact_faces, normal_floor=self.contact_floor,
                                 model_margin=self.contact_margin)

    @property
    def cbf(self) -> CBFConfig | None:
        if self.skill == "grasp":
            return None
        # the friction and contact rows are solved by DAQP (CBFConfig.friction_mu, tsigl.control.cbf_contact)
        if self.friction_mu is not None or self.contact_mu is not None:
            return CBFConfig(skill=self.skill, f_min=self.f_min, f_max=self.f_max, k_max=self.k_upper,
                             friction_mu=self.friction_mu, method="reference")
        return CBFConfig(skill=self.skill, f_min=self.f_min, f_max=self.f_max, k_max=self.k_upper)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def methods_for_skill(skill: str) -> tuple[str, ...]:
    """The methods that fit ``skill`` (see :data:`METHOD_SKILLS`)."""
    return tuple(m for m in METHODS if skill in METHOD_SKILLS[m])


def check_method(method: str, skill: str | None = None) -> None:
    """Raise ``ValueError`` if ``method`` is unknown or (given ``skill``) does not fit ``skill``."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    if skill is not None and skill not in METHOD_SKILLS[method]:
        raise ValueError(f"method {method!r} does not fit skill {skill!r}; valid methods for it: "
                         f"{', '.join(methods_for_skill(skill))}")


def with_method(cfg: TaskConfig, method: str) -> TaskConfig:
    """``cfg`` with ``method`` and the fields it implies (see :data:`METHODS`); the method must fit the skill."""
    check_method(method, cfg.skill)
    return dataclasses.replace(cfg, method=method, **METHODS[method])


class SuccessTracker:
    """Per-env goal bookkeeping (pure logic, no physics).

    ``update(within)`` with a (N,) bool "error within δ this step" returns ``(success, timeout)``:
    success when the error has been within δ for ``hold_steps`` consecutive steps (the hold counter
    and the goal timer then restart); timeout when a goal's timer reaches ``goal_steps`` without one.
    ``successes`` counts consecutive successes of the current episode.
    """

    def __init__(self, n_envs: int, hold_steps: int, goal_steps: int):
        if hold_steps < 1 or goal_steps < 1:
            raise ValueError(f"hold_steps and goal_steps must be >= 1, got {hold_steps}, {goal_steps}")
        self.hold_steps, self.goal_steps = hold_steps, goal_steps
        self.held = np.zeros(n_envs, dtype=int)
        self.goal_timer = np.zeros(n_envs, dtype=int)
        self.successes = np.zeros(n_envs, dtype=int)

    def reset(self, idx: np.ndarray) -> None:
        self.held[idx] = 0
        self.goal_timer[idx] = 0
        self.successes[idx] = 0

    def update(self, within: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        within = np.asarray(within, dtype=bool)
        self.held = np.where(within, self.held + 1, 0)
        self.goal_timer += 1
        success = self.held >= self.hold_steps
        self.successes += success
        self.held[success] = 0
        self.goal_timer[success] = 0
        timeout = ~success & (self.goal_timer >= self.goal_steps)
        return success, timeout


@dataclass
class StepResult:
    """What :meth:`Task.step` returns: obs (N, D) float32, reward (N,), terminated/truncated (N,) bool,
    and info (per-step metrics: ``reward/<name>`` (N,), ``successes_at_reset``, drop and CBF counts)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


class Task:
    """A batched skill task. ``reset()`` -> obs (N, D); ``step(actions (N, d))`` -> :class:`StepResult`.

    With ``autoreset`` (the default, for RL), envs that finish are reset inside ``step`` and the returned
    obs is that of the new episode; ``info["final_successes"]`` holds the finished episodes' counts.
    """

    def __init__(self, config: TaskConfig, autoreset: bool = True):
        if not isinstance(config, TaskConfig):
            raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
        self.config = cfg = config
        self.autoreset = autoreset
        self.n = cfg.n_envs
        self.fingers = cfg.fingers
        self.F = len(cfg.fingers)
        self._build_sim()
        self.controller = FTODGController(self.sim, ControllerConfig(ftodg=cfg.ftodg))
        self.sim.control_fn = self.controller
        self.cbf = None
        if cfg.cbf is not None and cfg.use_cbf:
            self.cbf = (CBFFilter(cfg.cbf, cfg.ftodg) if cfg.contact_rows is None
                        else ContactCBFFilter(cfg.cbf, cfg.contact_rows, cfg.ftodg))
        self.tracker = SuccessTracker(self.n, cfg.hold_steps, cfg.goal_steps)
        self.num_actions = cfg.num_actions
        r = self.sim.readout(self.fingers)
        self._jmask = r.joint_mask  # (F, n)
        fi = self.sim.finger_indices(self.fingers)
        jidx = self.sim.finger_joint_index[fi][self._jmask]
        self._jlo, self._jhi = self.sim.jnt_range[jidx, 0], self.sim.jnt_range[jidx, 1]
        self.x_d = np.zeros((self.n, 3))
        self.x_ref = np.zeros((self.n, 3))  # the controller's VF target: x_d, or on its way there (goal_ramp_speed)
        self.R_d = np.tile(np.eye(3), (self.n, 1, 1))
        self.anchor_pos = np.zeros((self.n, 3))
        self.anchor_rot = np.tile(np.eye(3), (self.n, 1, 1))
        #: size of each env's current goal as a fraction of the task's goal range, in [0, 1]: angle /
        #: goal_rot_max (reorient) or max_k |offset_k| / goal_pos_range_k (reposition); 0 for skill 1
        self.goal_size = np.zeros(self.n)
        self._ended_goal_size = self.goal_size.copy()
        self.a_filt = -np.ones((self.n, self.num_actions))
        self.K = np.zeros((self.n, self.F, max(cfg.gains_per_finger, 1)))
        self._k_rl = self.K.copy()  # the policy's gains of the current control period (unfiltered)
        self._substep_eps = np.zeros(self.n)
        if self.cbf is not None and cfg.cbf_rate == "physics":
            self.controller.gain_filter = self._filter_at_physics_step
        self.err = np.zeros((self.n, 3))
        self.err_prev = np.zeros((self.n, 3))
        self.episode_length = np.zeros(self.n, dtype=int)
        self.drops_total = 0
        self.obs_dim = self._raw_obs().shape[1]
        self.seed(cfg.seed)

    # ---- construction --------------------------------------------------------------------------
    def _build_sim(self) -> None:
        cfg = self.config
        pool = []  # (object name, grasp qpos, model, half extent max, spring rest posture)
        for name in cfg.object_names:
            gs = load_or_make_grasps(name, cfg.fingers)
            for k, model in enumerate(gs.models()):
                pool.append((name, gs.qpos[k], model, float(np.max(gs.objects[k].half_extents)), gs.spring_ref[k]))
        # every env gets a fixed (object, grasp) from the pool, objects evenly spread
        order = np.random.default_rng(cfg.seed).permutation(len(pool))
        by_obj: dict[str, list[int]] = {}
        for j in order:
            by_obj.setdefault(pool[j][0], []).append(int(j))
        names = list(cfg.object_names)
        assign = [by_obj[names[i % len(names)]][(i // len(names)) % len(by_obj[names[i % len(names)]])]
                  for i in range(self.n)]
        self.env_object = np.array([pool[j][0] for j in assign])
        self.grasp_qpos = np.stack([pool[j][1] for j in assign])
        self.obj_reach = np.array([pool[j][3] for j in assign]) + cfg.drop_margin
        models = []
        for j in assign:
            m = pool[j][2]
            set_step_settings(m, cfg.physics_dt, cfg.noslip_iterations)
            models.append(m)
        rand = RandomizationConfig(enabled=cfg.randomize)
        self.sim = BatchSim(models, SimConfig(n_envs=self.n, threads=cfg.threads, seed=cfg.seed,
                                              joint_stiffness=cfg.joint_stiffness, randomization=rand))
        self.grasp_hand_q = np.stack([pool[j][4] for j in assign])

    def seed(self, seed: int) -> None:
        """Reseed every random stream (goals, physics, noise, latency)."""
        cfg = self.config
        root = np.random.SeedSequence(seed)
        g_goal, g_sim, g_obs, g_act, g_lat = (np.random.default_rng(s) for s in root.spawn(5))
        self.rng = g_goal
        self.sim.rng = g_sim
        self._lat_rng = g_lat
        self.obs_line = DelayLine(self.n, self.obs_dim, cfg.obs_latency_max, cfg.obs_noise_std, g_obs)
        self.act_line = DelayLine(self.n, self.num_actions, cfg.action_latency_max, cfg.action_noise_std, g_act)

    # ---- goals and errors ----------------------------------------------------------------------
    def _sample_goals(self, idx: np.ndarray) -> None:
        cfg, m = self.config, len(idx)
        if cfg.skill == "reorient":
            axis = self.rng.normal(size=(m, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            frac = self.rng.uniform(0.0, 1.0, m)
            self.R_d[idx] = axis_angle_to_mat(axis, frac * cfg.goal_rot_max) @ self.anchor_rot[idx]
            self.x_d[idx] = self.anchor_pos[idx]
            self.goal_size[idx] = frac
        else:
            rng_ = np.array(cfg.goal_pos_range) if cfg.skill == "reposition" else np.zeros(3)
            u = self.rng.uniform(-1, 1, (m, 3))
            self.x_d[idx] = self.anchor_pos[idx] + u * rng_
            self.goal_size[idx] = np.abs(u).max(1) if cfg.skill == "reposition" else 0.0

    def _terms(self, x_d: np.ndarray | None = None):
        state = self.controller.hand_state()
        R_d = self.R_d if self.config.skill == "reorient" else None
        return state, ftodg_terms(state, self.config.ftodg, self.x_d if x_d is None else x_d, R_d)

    def _move_target(self, idx: np.ndarray | None = None) -> None:
        """The controller's VF target one control step further towards the goal (all of the way when the
        ramp is off or for ``idx``, the envs just reset: they start from their own VF, then ramp)."""
        speed = self.config.goal_ramp_speed
        if speed <= 0 or self.config.skill != "reposition":
            self.x_ref = self.x_d
            return
        if self.x_ref is self.x_d:
            self.x_ref = self.x_d.copy()
        if idx is not None:
            self.x_ref[idx] = self.anchor_pos[idx]
            return
        gap = self.x_d - self.x_ref
        dist = np.linalg.norm(gap, axis=1, keepdims=True)
        step = speed * self.config.control_dt
        self.x_ref += np.where(dist > step, gap * (step / np.maximum(dist, 1e-300)), gap)

    def _errors(self, state, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error vector (N, 3) for obs, per-component |e_k| (N, K), scalar distance (N,)) of the goal."""
        if self.config.skill == "reorient":
            angle = rotation_angle(self.R_d, state.obj_rot)
            # ω = 2 sin(θ) ω̂ -> per-component angles for the n / t reward terms
            comp = 2 * np.arcsin(np.clip(np.stack([terms.e_n, terms.e_t], 1) / 2, 0, 1))
            return terms.omega, comp, angle
        e = terms.e_pos
        return e, np.abs(e), np.linalg.norm(e, axis=1)

    # ---- reset ---------------------------------------------------------------------------------
    def reset(self, idx: np.ndarray | None = None, seed: int | None = None) -> np.ndarray:
        """Reset envs ``idx`` (all by default; ``seed`` reseeds first) and return the obs of all envs."""
        if seed is not None:
            self.seed(seed)
        idx = np.arange(self.n) if idx is None else np.atleast_1d(np.asarray(idx, dtype=int))
        if idx.size:
            self._reset_envs(idx)
        raw = self._raw_obs()
        if idx.size:
            self.obs_line.reset(idx, raw[idx])
        self._obs = self.obs_line.push(raw) if idx.size == self.n else self._obs
        if idx.size != self.n:
            self._obs = self._obs.copy()
            self._obs[idx] = raw[idx]
        return self._obs.astype(np.float32)

    def _reset_envs(self, idx: np.ndarray) -> None:
        cfg = self.config
        self.sim.set_state(idx, self.grasp_qpos[idx], randomize=True)
        self.sim.set_spring_reference(idx, self.grasp_hand_q[idx])
        state = self.controller.hand_state()
        terms = ftodg_terms(state, cfg.ftodg)
        self.anchor_pos[idx] = terms.x_vf[idx]
        self.anchor_rot[idx] = state.obj_rot[idx]
        self._sample_goals(idx)
        self.tracker.reset(idx)
        self.episode_length[idx] = 0
        self.a_filt[idx] = -1.0
        self.K[idx] = 0.0
        self._move_target(idx)
        self.act_line.reset(idx, -np.ones((len(idx), self.num_actions)))
        lat = self._lat_rng.integers(0, cfg.obs_latency_max + 1, len(idx))
        self.obs_line.latency[idx] = lat
        self.act_line.latency[idx] = self._lat_rng.integers(0, cfg.action_latency_max + 1, len(idx))
        self._apply_gains()
        state, terms = self._terms()
        e, _, _ = self._errors(state, terms)
        self.err[idx] = e[idx]
        self.err_prev[idx] = e[idx]

    # ---- gains ---------------------------------------------------------------------------------
    def _apply_gains(self, K: np.ndarray | None = None) -> None:
        c = self.controller
        c.x_d = self.x_ref
        c.R_d = self.R_d if self.config.skill == "reorient" else None
        K = self.K if K is None else K
        if self.config.skill == "reposition":
            c.P = K
        elif self.config.skill == "reorient":
            c.O_n, c.O_t = split_reorient_gains(K)

    def _filter_at_physics_step(self, state, terms) -> None:
        """The controller's gain_filter with ``cbf_rate="physics"``: re-filter K_RL for this physics step."""
        res = self._filter(self._k_rl, state, terms)
        np.maximum(self._substep_eps, res.eps, out=self._substep_eps)
        self._apply_gains(res.K)

    def _filter(self, k_rl: np.ndarray, state, terms):
        """The CBF on K_RL for this state; the contact rows also get the fingertips' contact sensing."""
        if isinstance(self.cbf, ContactCBFFilter):
            tc = self.sim.tip_contacts(self.fingers)
            return self.cbf(k_rl, state, terms, tc.touching, tc.normal)
        return self.cbf(k_rl, state, terms)

    def gains_from_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions (N, d) in [-1, 1] -> K_RL (N, F, G) in [0, K_max] (no filter)."""
        G = self.config.gains_per_finger
        k = (np.clip(actions, -1, 1) + 1.0) / 2.0 * self.config.k_upper
        return k.reshape(self.n, self.F, G)

    # ---- observation ---------------------------------------------------------------------------
    def _raw_obs(self) -> np.ndarray:
        r = self.sim.readout(self.fingers)
        q = r.q[:, self._jmask]
        qd = r.qd[:, self._jmask]
        tipv = np.einsum("nfkj,nfj->nfk", r.J, r.qd)
        cfg = self.config
        err_scale = 1.0 / (0.01 if cfg.skill != "reorient" else 0.5)
        parts = [
            2 * (q - self._jlo) / (self._jhi - self._jlo) - 1,
            qd / 5.0,
            ((r.tips - GRASP_CENTRE) / 0.05).reshape(self.n, -1),
            (tipv / 0.1).reshape(self.n, -1),
            self.err * err_scale,
            (self.err - self.err_prev) / cfg.control_dt * err_scale * 0.1,
        ]
        if cfg.skill == "reorient":
            parts += [self.R_d[:, :, :2].reshape(self.n, 6), r.obj_rot[:, :, :2].reshape(self.n, 6)]
        else:
            parts.append((self.x_d - GRASP_CENTRE) / 0.05)
        k_up = cfg.k_upper if cfg.k_upper > 0 else 1.0
        parts.append((2 * self.K.reshape(self.n, -1) / k_up - 1) if cfg.gains_per_finger else np.zeros((self.n, 1)))
        return np.concatenate(parts, axis=1)

    # ---- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        cfg = self.config
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.n, self.num_actions):
            raise ValueError(f"actions must have shape {(self.n, self.num_actions)}, got {actions.shape}")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or inf")
        a = np.clip(self.act_line.push(np.clip(actions, -1, 1)), -1, 1)
        self.a_filt = cfg.action_filter * a + (1 - cfg.action_filter) * self.a_filt
        info: dict[str, Any] = {}
        band_violation = np.zeros(self.n)
        cbf_changed = np.zeros(self.n, dtype=bool)
        eps = np.zeros(self.n)
        if cfg.gains_per_finger:
            k_rl = self._k_rl = self.gains_from_actions(self.a_filt)
            self._move_target()
            state, terms = self._terms(self.x_ref)
            if self.cbf is not None:
                res = self._filter(k_rl, state, terms)
                self.K = res.K
                cbf_changed, eps = res.changed, res.eps
                h_min, h_max = res.h_min_before, res.h_max_before
            else:
                self.K = k_rl
                a_rows, b_rows = grasp_force_rows(state, terms, cfg.ftodg, cfg.skill)
                p = np.einsum("nfg,nfg->nf", a_rows, k_rl) + b_rows
                h_min, h_max = p - cfg.f_min, cfg.f_max - p
            band_violation = (np.maximum(0, -h_min) + np.maximum(0, -h_max)).sum(1)
        self._apply_gains()
        self._substep_eps[:] = 0.0
        self.sim.step(cfg.substeps)
        if self.controller.gain_filter is not None:  # ε > 0 at any physics step of the period counts
            eps = np.maximum(eps, self._substep_eps)
        self.episode_length += 1

        state, terms = self._terms()
        self.err_prev = self.err
        e, comp, dist = self._errors(state, terms)
        self.err = e
        success, drop, terminated, truncated = self._track(dist <= cfg.delta, state.tips, state.obj_pos)

        # reward: a dict of named terms (already multiplied by their scales)
        lam = cfg.rew_rot_error if cfg.skill == "reorient" else cfg.rew_pos_error
        rew = {
            "error": lam * comp.sum(1),
            "maintain": cfg.rew_maintain * (comp <= cfg.delta).sum(1),
            "success": cfg.rew_success * success,
            "drop": cfg.r_drop * drop,
            "band": -cfg.band_penalty * band_violation,
        }
        info.update(error=dist, cbf_changed=cbf_changed, cbf_eps=eps, band_violation=band_violation)
        return self._finish_step(rew, info, success, drop, terminated, truncated)

    def _track(self, within: np.ndarray, tips: np.ndarray, obj_pos: np.ndarray):
        """Goal bookkeeping of a step: successes (new goals drawn), drops, terminated and truncated (N,)."""
        success, timeout = self.tracker.update(within)
        self._ended_goal_size = self.goal_size.copy()  # before new goals replace the reached ones
        if success.any():
            self._sample_goals(np.flatnonzero(success))
        reach = np.linalg.norm(tips - obj_pos[:, None, :], axis=-1).max(1)
        drop = reach > self.obj_reach
        terminated = drop | (self.tracker.successes >= self.config.max_successes)
        return success, drop, terminated, timeout & ~terminated

    def _finish_step(self, rew: dict[str, np.ndarray], info: dict[str, Any], success: np.ndarray, drop: np.ndarray,
                     terminated: np.ndarray, truncated: np.ndarray) -> StepResult:
        """Shared end of a step: sum the named reward terms, count drops, push the obs, autoreset."""
        reward = sum(rew.values())
        done = terminated | truncated
        self.drops_total += int(drop.sum())
        info.update({f"reward/{k}": v for k, v in rew.items()})
        info.update(
            success=success, drop=drop, timeout=truncated, goal_size=self._ended_goal_size,
            successes=self.tracker.successes.copy(),
            final_successes=np.where(done, self.tracker.successes, -1),
        )
        # the obs of this step (before resets), through latency and noise
        raw = self._raw_obs()
        obs = self.obs_line.push(raw)
        if self.autoreset and done.any():
            idx = np.flatnonzero(done)
            info["terminal_obs"] = obs.astype(np.float32)
            self._reset_envs(idx)
            raw = self._raw_obs()
            self.obs_line.reset(idx, raw[idx])
            obs = obs.copy()
            obs[idx] = raw[idx]
        self._obs = obs
        return StepResult(obs.astype(np.float32), reward.astype(np.float64), terminated, truncated, info)

    def close(self) -> None:
        self.sim.close()


__all__ = [
    "END_TO_END_METHODS",
    "EVALUATION_OBJECTS",
    "FTODG_BASELINE_ACTION",
    "METHODS",
    "METHOD_SKILLS",
    "SKILLS",
    "TRAINING_OBJECTS",
    "StepResult",
    "SuccessTracker",
    "Task",
    "TaskConfig",
    "check_method",
    "methods_for_skill",
    "rotation_angle",
    "with_method",
]
