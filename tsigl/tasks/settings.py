"""The settings groups of a task, one frozen dataclass per concern, each validated when it is made.

:class:`~tsigl.tasks.config.TaskConfig` holds one of each: :class:`PhysicsSettings` (the simulation),
:class:`ControllerSettings` (FTODG and the action path to it), :class:`FilterSettings` (the CBF QP and its
rows), :class:`GoalSettings` (goals and success), :class:`NoiseSettings` (observation and action noise and
latency) and :class:`RewardSettings`. A setting's name is unique across the groups, so that the flat name a
run recorded before the groups existed (``k_max``) still names one setting (``filter.k_max``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tsigl.control.cbf_contact import ContactRowsConfig
from tsigl.hand.model import NOSLIP_ITERATIONS, PHYSICS_DT

#: Our additions to the contact rows, each with its "off" value: set to anything else, they need the contact
#: rows (method tsigl-safe), and the grasp screen (:mod:`tsigl.tasks.grasp_screen`), whose file names omit
#: them, must run without them.
CONTACT_ROW_ADDITIONS: dict[str, Any] = {"contact_decay": 1.0, "contact_torque": None}


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")


def _non_negative(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and v >= 0):
            raise ValueError(f"{name} must be >= 0, got {v}")


def _count(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0")


def _flag(obj: Any, *names: str) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            raise ValueError(f"{name} must be true or false, got {getattr(obj, name)!r}")


def _triple(obj: Any, name: str) -> tuple[float, float, float]:
    value = getattr(obj, name)
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from None
    object.__setattr__(obj, name, out)
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class PhysicsSettings:
    """The simulation: step, solver, control period, randomization and what counts as a drop."""

    physics_dt: float = PHYSICS_DT
    """Physics step, s (written into every model's ``opt.timestep``); 2 ms, the hand model's
    (:data:`tsigl.hand.model.PHYSICS_DT` says what else was measured)."""
    noslip_iterations: int = NOSLIP_ITERATIONS
    """MuJoCo noslip post-solver iterations, written into every model's ``opt.noslip_iterations``; 0 turns
    the noslip solver off. 10, the hand model's: noslip removes the residual tangential creep of soft
    contacts at about a third of the cost of a physics step on the grasp scenes, and TSIGL trained with
    more drops without it (docs/findings/training-speed.md)."""
    control_dt: float = 0.05
    """Control period, s (20 Hz); must be an integer multiple of ``physics_dt``."""
    randomize: bool = True
    """Physics randomization at every reset (friction, joint properties, object mass)."""
    drop_margin: float = 0.02
    """A drop: some tip farther than (object's largest half extent + this) from the object centre, m."""

    def __post_init__(self) -> None:
        _positive(self, "physics_dt", "control_dt", "drop_margin")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_dt {self.control_dt} s must be an integer multiple of physics_dt "
                             f"{self.physics_dt} s")
        _count(self, "noslip_iterations")
        _flag(self, "randomize")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))


@dataclass(frozen=True)
class ControllerSettings:
    """FTODG's own constants and the path from the policy's action to its gains."""

    f_d: float | tuple[float, ...] = 400.0
    """FTODG stable-grasp stiffness f_d, N/m: one for every finger, or one per finger in the order of the
    task's ``fingers`` (the paper's f_d,i; also the weights of the virtual frame, eq. 1)."""
    damping: float = 0.05
    """FTODG joint damping C, N·m·s/rad."""
    joint_stiffness: float = 0.25
    """Passive joint springs, N·m/rad, with rest posture = the grasp's hand posture at every reset. The
    skill-3 presets set 0.1 (on the same goals, K_max reached 59 % of goals up to 0.3 rad at 0.25, 72 % at
    0.1 and 76 % at 0: the springs resist tilting the object)."""
    action_filter: float = 0.5
    """Weight α of the new action in the moving average a_f ← α a + (1 − α) a_f (1 = no filter)."""
    f_d_scale: float = 1.0
    """Our addition (1 = the paper's f_d): every finger's f_d is this many times the one it is given. A lighter
    grasp presses less on the contacts, so the same gains tilt the object further (skill 3). Set by
    "tsigl-safe" in skill 3; a scale rather than an f_d, so that switching methods resets it and a user's own
    ``f_d`` still applies."""
    thumb_f_d_scale: float = 1.0
    """Our addition (1 = the paper's f_d): the thumb's f_d is this many times the one it is given (``f_d``, or
    its own value of a per-finger ``f_d``). A heavier thumb pulls the virtual frame towards it (eq. 1), so the
    fingers opposite it push more nearly along their contact normals. Set by "tsigl-safe" in skill 2."""
    goal_ramp_speed: float = 0.0
    """Our addition, skill 2 only (0 = off, the paper's goal step): the controller's VF target moves to a
    new goal at this speed, m/s, one move per control step, instead of jumping to it; the goal, the
    error in the observation and the success test stay the task's. The filter sees the moving target."""

    def __post_init__(self) -> None:
        if isinstance(self.f_d, (list, tuple)):  # per finger (a run's config.json holds a list)
            object.__setattr__(self, "f_d", tuple(self.f_d))
            if not self.f_d or any(isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)
                                                                and v > 0) for v in self.f_d):
                raise ValueError(f"f_d must be > 0 N/m for every finger, got {self.f_d!r}")
        else:
            _positive(self, "f_d")
        _positive(self, "f_d_scale")
        _positive(self, "thumb_f_d_scale")
        _non_negative(self, "damping", "joint_stiffness", "goal_ramp_speed")
        if not 0 < self.action_filter <= 1:
            raise ValueError(f"action_filter must lie in (0, 1], got {self.action_filter}")


@dataclass(frozen=True)
class FilterSettings:
    """The CBF QP that filters the policy's gains: its force band, gain bound, rate and optional rows."""

    use_cbf: bool = True
    """Filter the gains with the CBF QP (16)."""
    k_max: float | None = None
    """K_max of every gain (N/m for P, N for O); None = 2000 N/m for reposition, 10 N for reorient.
    Measured (8 envs, no CBF, all gains at K_max for 3 s): P = 300 N/m closed ~40 % of a 1 cm goal
    error, 1000 N/m ~70 %, 3000 N/m ~75 % with drops; O = 5-15 N reached 0.1 rad on some goals only.
    The skill-3 preset sets 25 N since its task revision 2 (:data:`tsigl.tasks.skills.SKILL3_K_MAX`), the
    bound at which mid gains reach about 94 % of goals up to 0.44 rad."""
    f_min: float = 4.0
    """CBF lower projected grasp force, N. Measured stable grasp at f_d = 400: 7-16 N per finger."""
    f_max: float = 25.0
    """CBF upper projected grasp force, N."""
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
    contact_decay: float = 1.0
    """Our addition, γ in (0, 1] of the contact rows' slack decay (1 = off): per control step each row's
    slack may fall to no less than 1 − γ of its slack at the gains applied before, a discrete-time CBF
    condition in the gains (:class:`tsigl.control.cbf_contact.ContactRowsConfig`)."""
    contact_torque: float | None = None
    """Our addition, torque rows of the contact rows (None = off): each grasping joint's commanded torque
    stays within this fraction, in (0, 1], of its motor limit, which the simulator clips it to
    (:class:`tsigl.control.cbf_contact.ContactRowsConfig`)."""

    def __post_init__(self) -> None:
        _flag(self, "use_cbf")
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
            _ = self.contact_rows  # validates mu, faces, floor, margin, decay and torque fraction
        else:
            for name, off in CONTACT_ROW_ADDITIONS.items():
                if getattr(self, name) != off:
                    raise ValueError(f"{name}={getattr(self, name)} needs the contact rows (method tsigl-safe); "
                                     "without them it would change nothing")
        if self.k_max is not None and not self.k_max > 0:
            raise ValueError(f"k_max must be > 0, got {self.k_max}")
        if not 0 <= self.f_min < self.f_max:
            raise ValueError(f"need 0 <= f_min < f_max, got {self.f_min}, {self.f_max}")

    @property
    def contact_rows(self) -> ContactRowsConfig | None:
        """The CBF's rows about the measured contact normal, or None (off)."""
        if self.contact_mu is None:
            return None
        return ContactRowsConfig(mu=self.contact_mu, faces=self.contact_faces, normal_floor=self.contact_floor,
                                 model_margin=self.contact_margin, decay=self.contact_decay,
                                 torque_fraction=self.contact_torque)


@dataclass(frozen=True)
class GoalSettings:
    """The goals: tolerance, timing, the episode's success cap and the goal distributions of skills 2 and 3."""

    delta: float = 0.0025
    """Success tolerance δ: m on ‖X_d − X_VF‖ (skills 1-2) or rad on the object's rotation error (3)."""
    goal_time: float = 4.0
    """T, time allowed per goal, s (the timer restarts at every success)."""
    hold_time: float = 1.5
    """Time the error must stay within δ for a success, s."""
    max_successes: int = 50
    """Consecutive successes that end an episode (terminated)."""
    stagger_starts: bool = False
    """Cut each env's first episode after U{1 … max_successes} successes (ours, not the paper's), so that
    the envs' episodes stop ending together. Envs that start in step end their 50-success episodes in step,
    and a success EMA over resets then samples the schedule, not the policy: in our training curves it
    oscillates with a period of about 1,500 control steps. A cut episode ends truncated (PPO bootstraps it,
    as at a time-out), counts as no time-out, and its successes are left out of the EMA. Training only:
    an evaluation, which counts the successes at each env's first reset, refuses it."""
    goal_pos_range: tuple[float, float, float] = (0.0095, 0.0095, 0.0095)
    """Half-widths of the uniform goal offset of X_d from the X_VF at reset (plus :attr:`goal_pos_offset`),
    m (x, y in the VF plane, z along the palm normal); unpublished, our choice. The consecutive-success
    count is about q / (1 − q) for a per-goal success rate q, so the range is calibrated where fixed mid
    gains (the paper's FTODG baseline) reach about 94 % of the goals. Measured on grasp version 2 with
    fixed-gain FTODG on the training objects (``tsigl eval --policy ftodg --task skill2-reposition
    --objects train --envs 32 --max-steps 400 --ftodg-action 0 --set goal_pos_range=R,R,R --json``, the
    mean of the objects' ``goal_success_rate``): R = 6 mm 0.999, 8 mm 0.984, 9 mm 0.959, 9.5 mm 0.949,
    10 mm 0.927; K_max (``--ftodg-action 1``) at 9.5 mm 0.988, with 10 drops in 128 envs × 400 steps. At
    9.5 mm the median distance between consecutive goals is 12.6 mm, 5.0 δ (``tsigl goals``), inside the
    grasps' reach (``tsigl workspace``: medians of 10-28 mm per direction;
    docs/findings/workspace.md). Grasp version 1 left the hand 1-5 mm in some directions, so its range was
    (4, 4, 2) mm (:data:`tsigl.tasks.skills.VERSION_1_GOALS`), a median step of 1.8 δ."""
    goal_pos_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre of the skill-2 goal box relative to the X_VF at reset, m (ours): the box need not be centred
    where the grasp starts, when the grasp has more room one way than the other."""
    goal_rot_max: float = 0.3
    """Largest goal rotation from the object's orientation at reset, rad, about a random axis
    (:attr:`goal_rot_axis_weights`; angle uniform in [0, goal_rot_max]). The skill-3 preset sets 0.44 about
    axes in the x-z plane at K_max 25 N (task revision 2), calibrated on grasp version 2 with fixed-gain
    FTODG on the training objects (``tsigl eval --policy ftodg --task skill3-reorient --objects train
    --envs 16 --max-steps 400 --ftodg-action A --set goal_rot_max=R --set k_max=K --json``, the mean of the
    objects' ``goal_success_rate``): mid gains (A = 0) at R = 0.43 rad reach 0.885, 0.944, 0.962 at K = 20,
    25, 30 N, and at 0.44 rad and 25 N 0.950; K_max (A = 1) there 0.968, with 5 drops. The median angle
    between consecutive goals is then 0.306 rad, 3.1 δ (``tsigl goals``; 0.299 at 0.43 rad). Revision 1
    set 0.22 rad at the skill's first K_max of 10 N (mid gains 0.931, K_max 0.993, no drop; 0.35 rad fell to
    0.676), 1.5 δ: at 10 N the grasps' tilt about x reaches 0.1-0.36 rad, about z 0.2-0.53 rad, about y a
    few hundredths (``tsigl workspace --task skill3-reorient``, docs/findings/workspace.md). Grasp version
    1's presets set 0.12 about a uniform axis (mid gains 95 %, K_max 99 %)."""
    goal_rot_axis_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Skill 3 (ours): the goal rotation's axis is a standard normal draw scaled by these per world axis (x
    across the fingers, y from the fingers to the thumb, z along the palm normal), then normalized: (1, 1, 1)
    is a uniform axis, a zero leaves that axis out. The grasps cannot tilt the object about y beyond a few
    hundredths of a radian (``tsigl workspace --task skill3-reorient``), so goals about it are goals no gain
    reaches."""

    def __post_init__(self) -> None:
        _positive(self, "delta", "goal_time", "hold_time")
        if self.hold_time > self.goal_time:
            raise ValueError(f"hold_time {self.hold_time} s exceeds goal_time {self.goal_time} s")
        _flag(self, "stagger_starts")
        if isinstance(self.max_successes, bool) or not isinstance(self.max_successes, int) or self.max_successes < 1:
            raise ValueError(f"max_successes must be a positive integer, got {self.max_successes}")
        r = _triple(self, "goal_pos_range")
        if len(r) != 3 or not all(math.isfinite(v) and v >= 0 for v in r):
            raise ValueError(f"goal_pos_range must be 3 values >= 0, got {r}")
        o = _triple(self, "goal_pos_offset")
        if len(o) != 3 or not all(math.isfinite(v) for v in o):
            raise ValueError(f"goal_pos_offset must be 3 finite values (m), got {o}")
        w = _triple(self, "goal_rot_axis_weights")
        if len(w) != 3 or not all(math.isfinite(v) and v >= 0 for v in w) or not any(w):
            raise ValueError(f"goal_rot_axis_weights must be 3 values >= 0, not all zero, got {w}")
        _non_negative(self, "goal_rot_max")


@dataclass(frozen=True)
class NoiseSettings:
    """Noise and latency on the observations and the actions (the paper's robustness randomization)."""

    obs_noise_std: float = 0.01
    """Gaussian noise on the (scaled, ~unit-range) observations."""
    obs_latency_max: int = 1
    """Largest observation latency, control steps (each env draws one in [0, max] at reset)."""
    action_noise_std: float = 0.02
    """Gaussian noise on the actions, in action units ([-1, 1])."""
    action_latency_max: int = 1
    """Largest action latency, control steps."""

    def __post_init__(self) -> None:
        _non_negative(self, "obs_noise_std", "action_noise_std")
        _count(self, "obs_latency_max", "action_latency_max")


@dataclass(frozen=True)
class RewardSettings:
    """The reward's weights: the error terms, the maintain and success bonuses, and the soft baselines' penalties."""

    rew_pos_error: float = -50.0
    """λ_k for k = x, y, z, per m of |e_k| (skills 1-2)."""
    rew_rot_error: float = -2.0
    """λ_k for k = n, t, per rad of error (skill 3)."""
    rew_maintain: float = 0.1
    """r_maintain,k per step while |e_k| ≤ δ (per component)."""
    rew_success: float = 25.0
    """Bonus at each success."""
    r_drop: float = 0.0
    """Reward at a drop (0 for TSIGL; negative for the soft baselines)."""
    band_penalty: float = 0.0
    """Soft-constraint penalty per N of predicted force outside [f_min, f_max] (0 for TSIGL)."""

    def __post_init__(self) -> None:
        for name in ("rew_pos_error", "rew_rot_error", "rew_maintain", "rew_success", "r_drop", "band_penalty"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")


#: The groups of :class:`~tsigl.tasks.config.TaskConfig`, by the attribute that holds each.
GROUPS: dict[str, type] = {"physics": PhysicsSettings, "controller": ControllerSettings, "filter": FilterSettings,
                           "goals": GoalSettings, "noise": NoiseSettings, "reward": RewardSettings}
