"""The settings of one batched skill task: :class:`TaskConfig`, validated when it is made, and what it implies.

It holds the task's identity (skill, hand, fingers, method, objects, grasp set, envs, seed) and one group of
settings per concern (:mod:`tsigl.tasks.settings`), and derives the control loop's numbers (substeps, hold
and goal steps, the action dimension) and the configs of the controller, the CBF filter and its contact
rows. Settings are named ``group.name`` or by name alone (:func:`flatten_settings`), and a run's recorded
config loads in either form (:meth:`TaskConfig.from_dict`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from tsigl.control.cbf import DEFAULT_K_MAX, CBFConfig
from tsigl.control.cbf_contact import ContactRowsConfig
from tsigl.control.ftodg import FTODGConfig
from tsigl.hand.description import HandDescription
from tsigl.hand.hands import DEFAULT_HAND, hand_description
from tsigl.objects import resolve_objects
from tsigl.tasks.methods import END_TO_END_METHODS, METHODS, SKILLS
from tsigl.tasks.settings import (  # noqa: F401  (CONTACT_ROW_ADDITIONS re-exported: its readers import it from here)
    CONTACT_ROW_ADDITIONS,
    GROUPS,
    ControllerSettings,
    FilterSettings,
    GoalSettings,
    NoiseSettings,
    PhysicsSettings,
    RewardSettings,
)


#: The grasp layouts (:data:`tsigl.tasks.grasps.LAYOUTS`) and the one new tasks use. Version 1 is the first
#: reproduction's (its runs recorded no version, and mean 1); version 2 was chosen for workspace.
GRASP_VERSIONS: tuple[int, ...] = (1, 2)
GRASP_VERSION = 2
#: The fields added with grasp versions, at the value every task made before them had: what a run's
#: ``config.json`` or a screen's task means by leaving them out, and part of version 1's presets.
VERSION_1_FIELDS: dict[str, Any] = {"grasp_version": 1, "goal_pos_offset": (0.0, 0.0, 0.0),
                                    "goal_rot_axis_weights": (1.0, 1.0, 1.0), "task_revision": 1}
#: Revisions of a skill's preset on one grasp version (TaskConfig.task_revision); see tsigl.tasks.skills.
TASK_REVISIONS: tuple[int, ...] = (1, 2)


@dataclass(frozen=True, init=False)
class TaskConfig:
    """One skill task over N environments. Defaults: skill 2 (VF reposition).

    The task's identity (skill, hand, fingers, method, objects, grasp set, envs, seed) is held here; every
    other setting lives in one of six groups by concern: :attr:`physics`, :attr:`controller`, :attr:`filter`,
    :attr:`goals`, :attr:`noise` and :attr:`reward` (:mod:`tsigl.tasks.settings`), read as
    ``cfg.filter.k_max``. Make and change one with settings by their dotted name or their name alone, which
    is unique across the groups and is the name runs recorded before the groups existed:
    ``TaskConfig(skill="reorient", **{"filter.k_max": 8.0})``, ``dataclasses.replace(cfg, k_max=8.0)``, or a
    whole group, ``TaskConfig(filter=FilterSettings(...))``; a setting given by name wins over its group.
    """

    skill: str = "reposition"
    """"grasp" (skill 1, hold still, no RL gains), "reposition" (skill 2) or "reorient" (skill 3)."""
    fingers: tuple[str, ...] = ("th", "ff", "mf")
    """Fingers in the grasp: (th, ff, mf) for skills 1-2, (th, ff, mf, rf) for skill 3."""
    hand: str = DEFAULT_HAND
    """The hand: a shipped hand's name (:data:`tsigl.hand.hands.HANDS`) or a hand description file (.json,
    :func:`tsigl.hand.hands.load_description_file`). Its description names the fingers, joints and motors."""
    method: str = "tsigl"
    """Training method, one of :data:`METHODS`; sets ``use_cbf``, ``r_drop``, ``band_penalty``, ``friction_mu``
    and ``cbf_rate``."""
    objects: str | tuple[str, ...] = "train"
    """Objects of the envs: "train" (cube, cuboid, cylinder, cone), "eval" or names."""
    n_envs: int = 96
    """Number of parallel environments."""
    seed: int = 0
    """Seed of goals, grasp assignment, physics randomization, noise and latency."""
    threads: int | None = None
    """Simulator worker threads; None = every core."""
    grasp_version: int = GRASP_VERSION
    """Which grasp layout the task's cached grasps come from (:data:`tsigl.tasks.grasps.LAYOUTS`): 1, the
    first reproduction's, whose grasps leave the hand little room to move; 2, chosen for workspace. Part of
    each grasp file's name, so a run records it with its grasp files."""
    task_revision: int = 1
    """Which revision of its skill's preset the task is, on its grasp version (ours): 1, the goals and gain
    bound first calibrated with the grasp version; 2, skill 3's goals of 3 δ (goal range 0.44 rad, K_max of
    the O gains 25 N; :mod:`tsigl.tasks.skills`). The presets set it; a run records it, so that its numbers
    are told apart from those of the same skill's other revisions (``tsigl claims``). It is a record of the
    settings the preset chose, not a switch: it changes no setting itself. A run that recorded none was
    made before revisions existed: 1."""
    grasp_screen: bool = False
    """Our addition (False = the paper's pool of every cached grasp): start only from the cached grasps that
    K_max through the paper's filter did not drop in the grasp screen (:mod:`tsigl.tasks.grasp_screen`).
    Set by "tsigl-safe"."""
    obs_contacts: bool = False
    """Our addition (False = the paper's observation): append the fingertips' contact sensing, as tactile
    tips report it, per finger whether it touches the object (±1) and the unit normal of its deepest
    contact, world frame (zero where it does not touch). It gives a policy what the gains alone cannot
    tell it: where each contact sits on the tip and when one is lost."""
    physics: PhysicsSettings = PhysicsSettings()
    """The simulation: step, solver, control period, randomization, the drop criterion."""
    controller: ControllerSettings = ControllerSettings()
    """FTODG's constants and the action path to its gains."""
    filter: FilterSettings = FilterSettings()
    """The CBF QP's band, gain bound, rate and optional rows."""
    goals: GoalSettings = GoalSettings()
    """Tolerance, timing, success cap and goal distributions."""
    noise: NoiseSettings = NoiseSettings()
    """Observation and action noise and latency."""
    reward: RewardSettings = RewardSettings()
    """The reward's weights."""

    def __init__(self, **settings: Any) -> None:
        groups: dict[str, Any] = {}
        for name, cls in GROUPS.items():
            given = settings.pop(name, None)
            if isinstance(given, dict):  # a nested config.json
                given = cls(**given)
            if given is not None and not isinstance(given, cls):
                raise TypeError(f"TaskConfig {name} must be a {cls.__name__}, got {type(given).__name__}")
            groups[name] = given
        try:
            named = flatten_settings(settings)
        except ValueError as e:  # a wrong group or a setting named twice: a bad keyword, as dataclasses say it
            raise TypeError(str(e)) from None
        leaves: dict[str, dict[str, Any]] = {name: {} for name in GROUPS}
        top: dict[str, Any] = {}
        for leaf, value in named.items():
            if leaf in SETTING_GROUPS:
                leaves[SETTING_GROUPS[leaf]][leaf] = value
            elif leaf in _TOP_DEFAULTS:
                top[leaf] = value
            else:
                raise TypeError(f"unknown task setting {leaf!r}; valid settings: {', '.join(setting_names())}")
        for name, default in _TOP_DEFAULTS.items():
            object.__setattr__(self, name, top.get(name, default))
        for name, cls in GROUPS.items():
            base = groups[name]
            if base is None:
                value = cls(**leaves[name]) if leaves[name] else _GROUP_DEFAULTS[name]
            else:
                value = dataclasses.replace(base, **leaves[name]) if leaves[name] else base
            object.__setattr__(self, name, value)
        self.__post_init__()

    if not TYPE_CHECKING:
        def __getattr__(self, name: str) -> Any:
            # only reached for a missing attribute: a flat name of before the groups gets a pointer to its group
            if name in SETTING_GROUPS:
                raise AttributeError(f"TaskConfig has no attribute {name!r}: it is {SETTING_GROUPS[name]}.{name}")
            raise AttributeError(f"TaskConfig has no attribute {name!r}")

    def __post_init__(self) -> None:
        if self.skill not in SKILLS:
            raise ValueError(f"unknown skill {self.skill!r}; valid skills: {', '.join(SKILLS)}")
        object.__setattr__(self, "fingers", self.hand_description.check_fingers(tuple(self.fingers)))
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; valid methods: {', '.join(METHODS)}")
        if isinstance(self.n_envs, bool) or not isinstance(self.n_envs, int) or self.n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {self.n_envs}")
        for name in ("grasp_screen", "obs_contacts"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.grasp_version, bool) or self.grasp_version not in GRASP_VERSIONS:
            raise ValueError(f"unknown grasp_version {self.grasp_version!r}; valid: "
                             f"{', '.join(map(str, GRASP_VERSIONS))}")
        if isinstance(self.task_revision, bool) or self.task_revision not in TASK_REVISIONS:
            raise ValueError(f"unknown task_revision {self.task_revision!r}; valid: "
                             f"{', '.join(map(str, TASK_REVISIONS))}")
        if self.skill == "reorient" and len(self.fingers) < 4:
            raise ValueError("skill 'reorient' uses four fingers (th, ff, mf, rf)")
        if isinstance(self.controller.f_d, tuple) and len(self.controller.f_d) != len(self.fingers):
            raise ValueError(f"f_d has {len(self.controller.f_d)} values for the {len(self.fingers)} fingers "
                             f"{', '.join(self.fingers)}: give one, or one per finger")
        if isinstance(self.objects, list):
            object.__setattr__(self, "objects", tuple(self.objects))
        resolve_objects(self.objects)  # validates

    # ---- derived -------------------------------------------------------------------------------
    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return self.physics.substeps

    @property
    def hold_steps(self) -> int:
        return int(round(self.goals.hold_time / self.physics.control_dt))

    @property
    def goal_steps(self) -> int:
        return int(round(self.goals.goal_time / self.physics.control_dt))

    @property
    def object_names(self) -> tuple[str, ...]:
        return resolve_objects(self.objects)

    @property
    def hand_description(self) -> HandDescription:
        """The description of :attr:`hand` (a shipped hand, or its file read once)."""
        return hand_description(self.hand)

    @property
    def idle_posture(self) -> tuple[tuple[str, tuple[float, ...]], ...]:
        """The idle fingers' postures of this task's grasp layout where they differ from the hand's default
        (``()`` for a hand without layouts)."""
        layout = self.hand_description.grasp_layouts.get(self.grasp_version)
        return () if layout is None else layout.idle_posture

    @property
    def gains_per_finger(self) -> int:
        return {"grasp": 0, "reposition": 3, "reorient": 6}[self.skill]

    @property
    def num_actions(self) -> int:
        """Action dimension: the RL gains, or one joint target per hand joint for the end-to-end methods;
        skill 1 has one dummy action (ignored) so RL libraries accept it."""
        if self.method in END_TO_END_METHODS:
            return len(self.hand_description.joints)
        return max(1, self.gains_per_finger * len(self.fingers))

    @property
    def k_upper(self) -> float:
        """K_max of every gain: :attr:`FilterSettings.k_max`, or the skill's default where it is None."""
        if self.filter.k_max is not None:
            return float(self.filter.k_max)
        return 0.0 if self.skill == "grasp" else DEFAULT_K_MAX[self.skill]

    @property
    def ftodg_f_d(self) -> float | tuple[float, ...]:
        """FTODG's f_d as the controller gets it: :attr:`ControllerSettings.f_d` times
        :attr:`ControllerSettings.f_d_scale`, with the thumb's (the hand's first finger, where the task uses it)
        also times :attr:`ControllerSettings.thumb_f_d_scale`."""
        c = self.controller
        f_d = c.f_d if c.f_d_scale == 1.0 else (
            tuple(v * c.f_d_scale for v in c.f_d) if isinstance(c.f_d, tuple) else float(c.f_d) * c.f_d_scale)
        thumb = self.hand_description.fingers[0]
        if c.thumb_f_d_scale == 1.0 or thumb not in self.fingers:
            return f_d
        per_finger = f_d if isinstance(f_d, tuple) else (float(f_d),) * len(self.fingers)
        return tuple(v * c.thumb_f_d_scale if f == thumb else v for f, v in zip(self.fingers, per_finger))

    @property
    def ftodg(self) -> FTODGConfig:
        return FTODGConfig(fingers=self.fingers, f_d=self.ftodg_f_d, damping=self.controller.damping,
                           sense_object_orientation=self.skill == "reorient")

    @property
    def contact_rows(self) -> ContactRowsConfig | None:
        """The CBF's rows about the measured contact normal, or None (off)."""
        return self.filter.contact_rows

    @property
    def cbf(self) -> CBFConfig | None:
        if self.skill == "grasp":
            return None
        f = self.filter
        # the friction and contact rows are solved by DAQP (CBFConfig.friction_mu, tsigl.control.cbf_contact)
        if f.friction_mu is not None or f.contact_mu is not None:
            return CBFConfig(skill=self.skill, f_min=f.f_min, f_max=f.f_max, k_max=self.k_upper,
                             friction_mu=f.friction_mu, method="reference")
        return CBFConfig(skill=self.skill, f_min=f.f_min, f_max=f.f_max, k_max=self.k_upper)

    def setting(self, name: str) -> Any:
        """The value of one setting by its dotted name or its name alone (``"filter.k_max"``, ``"k_max"``,
        ``"seed"``)."""
        leaf = name_alone(name)
        if leaf in SETTING_GROUPS:
            return getattr(getattr(self, SETTING_GROUPS[leaf]), leaf)
        if leaf in _TOP_DEFAULTS:
            return getattr(self, leaf)
        raise ValueError(f"unknown task setting {name!r}; valid settings: {', '.join(setting_names())}")

    def to_dict(self) -> dict[str, Any]:
        """The config as a run records it: the task's identity, then one dict per group."""
        return {**{k: getattr(self, k) for k in _TOP_DEFAULTS},
                **{g: dataclasses.asdict(getattr(self, g)) for g in GROUPS}}

    def flat_dict(self) -> dict[str, Any]:
        """Every setting by its name alone, as runs recorded them before the groups existed: what the grasp
        screen's file names and a run's settings checks hash and compare, so that they did not change."""
        return flatten_settings(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskConfig:
        """The config a run recorded (:meth:`to_dict`), in either form: grouped, or flat as runs recorded it
        before the groups existed. A name TaskConfig does not know is a one-line error."""
        return cls(**flatten_settings(d))


#: The task's identity, the fields of TaskConfig outside the groups, with their defaults.
_TOP_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(TaskConfig) if f.name not in GROUPS}
#: Each group's defaults, made once.
_GROUP_DEFAULTS: dict[str, Any] = {name: cls() for name, cls in GROUPS.items()}
#: The group of each grouped setting, by its name alone (names are unique across the groups: checked here).
SETTING_GROUPS: dict[str, str] = {}
for _group, _cls in GROUPS.items():
    for _f in dataclasses.fields(_cls):
        assert _f.name not in SETTING_GROUPS and _f.name not in _TOP_DEFAULTS, f"setting {_f.name} named twice"
        SETTING_GROUPS[_f.name] = _group


def setting_names(dotted: bool = True) -> list[str]:
    """Every task setting: the identity's names, then each group's settings as ``group.name`` (or alone)."""
    return list(_TOP_DEFAULTS) + [f"{g}.{n}" if dotted else n for n, g in SETTING_GROUPS.items()]


def setting_defaults() -> dict[str, Any]:
    """Every setting's class default, by its name alone."""
    return TaskConfig().flat_dict()


def name_alone(key: str) -> str:
    """The name alone of the setting ``key`` names, dotted (``"filter.k_max"``) or not (``"k_max"``, returned
    as it is, known or not: the caller says what it accepts); a dotted name whose group does not hold that
    setting is a one-line ValueError."""
    group, _, leaf = key.rpartition(".")
    if group and SETTING_GROUPS.get(leaf) != group:
        raise ValueError(f"unknown task setting {key!r}; valid settings: {', '.join(setting_names())}")
    return leaf


def flatten_settings(d: dict[str, Any]) -> dict[str, Any]:
    """Task settings keyed by name alone, from a grouped dict (``{"filter": {"k_max": ...}}``), dotted names
    (``{"filter.k_max": ...}``) or flat names; a setting named twice is a one-line error."""
    out: dict[str, Any] = {}

    def put(key: str, value: Any) -> None:
        leaf = name_alone(key)
        if leaf in out:
            raise ValueError(f"task setting {leaf!r} given twice")
        out[leaf] = value

    for key, value in d.items():
        if key in GROUPS and isinstance(value, dict):
            for leaf, v in value.items():
                put(f"{key}.{leaf}", v)
        elif key in GROUPS and dataclasses.is_dataclass(value) and not isinstance(value, type):
            for leaf, v in dataclasses.asdict(value).items():
                put(f"{key}.{leaf}", v)
        else:
            put(key, value)
    return out


def hand_settings(hand: str, skill: str, method: str) -> dict[str, Any]:
    """The task settings ``hand``'s description sets for ``skill`` and ``method``
    (:attr:`~tsigl.hand.description.HandDescription.task_settings`: a preset's forces and gains are the
    Shadow Hand's; then :attr:`~tsigl.hand.description.HandDescription.method_settings`), as TaskConfig values.
    A setting the description names that TaskConfig lacks is a one-line error."""
    desc = hand_description(hand)
    fields = set(setting_names(dotted=False)) - {"hand", "skill", "fingers", "n_envs", "seed", "threads", "objects",
                                                  "method"}
    tables = {}
    for attr, keys in (("task_settings", {"grasp", "reposition", "reorient"}), ("method_settings", set(METHODS))):
        table = {k: _flat_or_unknown(v) for k, v in getattr(desc, attr).items()}
        tables[attr] = table
        bad = sorted(set().union(*map(set, table.values())) - fields)
        if bad:
            raise ValueError(f"hand {desc.name!r}: its {attr} name unknown task setting(s) {', '.join(bad)}; valid "
                             f"settings: {', '.join(sorted(fields))}")
        if set(table) - keys:
            raise ValueError(f"hand {desc.name!r}: its {attr} name {', '.join(sorted(set(table) - keys))}, not one "
                             f"of {', '.join(sorted(keys))}")
    settings = {**tables["task_settings"].get(skill, {}), **tables["method_settings"].get(method, {})}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}


def _flat_or_unknown(settings: dict[str, Any]) -> dict[str, Any]:
    """``settings`` by name alone where a dotted name is right; a wrong dotted name is kept, to be reported."""
    out = {}
    for key, value in settings.items():
        try:
            out[name_alone(key)] = value
        except ValueError:
            out[key] = value
    return out


def with_hand(cfg: TaskConfig, hand: str) -> TaskConfig:
    """``cfg`` on ``hand``, with the settings the hand sets for its skill and method (:func:`hand_settings`).
    A setting the caller gives afterwards still wins."""
    return dataclasses.replace(cfg, hand=hand, **hand_settings(hand, cfg.skill, cfg.method))
