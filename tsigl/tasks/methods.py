"""The methods compared on a task (the paper's and ours) and the TaskConfig fields each one sets.

:data:`METHODS` maps a method to its fields, :data:`METHOD_SKILLS` to the skills it fits;
:func:`with_method` applies one to a :class:`~tsigl.tasks.config.TaskConfig`. The constants are the
penalties, friction coefficients and contact rows the methods use, each with where its value comes from;
:data:`PAPER_BUDGET` is the paper's training budget of each task they train on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tsigl.tasks.config import TaskConfig

SKILLS: tuple[str, ...] = ("grasp", "reposition", "reorient")

#: The paper's training budget per task, control steps per env (40k for skill 2, 25k for skill 3; the
#: simplified skill 3 trains as long as skill 3). Here, with no MuJoCo import, so that the experiment
#: catalog the CLI's help reads can name it without the 'sim' extra.
PAPER_BUDGET: dict[str, int] = {
    "skill2-reposition": 40000,
    "skill3-reorient": 25000,
    "skill3-reorient-easy": 25000,
}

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
#: ...and the grasp screen (:mod:`tsigl.tasks.grasp_screen`): only grasps that K_max through the paper's
#: filter did not drop, since the drops that the rows left were those of a few grasps.
SAFE_GRASPS: dict[str, Any] = {"grasp_screen": True}
#: ...and, since revision 2, in skill 2 a thumb three times as stiff as the other fingers (f_d 1200 against
#: 400 N/m): the first and middle fingers then push more nearly along their contact normals, so the friction
#: rows leave FTODG its workspace (spam can −y 5.1 -> 7.4 mm) and K_max through the filter keeps its goals
#: (spam can 0.915 -> 0.974); four times lost the round tuna can's, and skill 3's prism lost at four times.
#: Since revision 3, in skill 3 a lighter grasp, every finger's f_d three quarters of the preset's (300 N/m):
#: a lighter grasp asks less normal force of the fingers, so the same orientation error commands a force
#: nearer the contact normal, and K_max through the filter keeps the prism's goals (0.914 -> 0.934, against
#: the paper filter's 0.970); no thumb weight did (0.914 at best). Skill 2 is revision 2's.
SAFE_STIFFNESS: dict[str, dict[str, Any]] = {"reposition": {"thumb_f_d_scale": 3.0}, "reorient": {"f_d_scale": 0.75}}
#: The f_d scales at the paper's f_d: what a method that does not set them resets them to, and what every run
#: and grasp screen from before they existed simulated (their records leave them out).
PAPER_F_D_SCALES: dict[str, float] = {"thumb_f_d_scale": 1.0, "f_d_scale": 1.0}

@dataclass(frozen=True)
class Method:
    """One method, everything about it in one record: the TaskConfig fields it sets, the skills it fits, the
    PPO settings it fixes, whether its policy outputs joint targets (the end-to-end task), how tables and
    plots name and draw it, its speed relative to TSIGL for the time estimates, and whether the filter
    benchmark runs it. The CLI, the experiments, the plots, the estimates and the benchmark read these
    records (through :data:`METHODS`, :data:`METHOD_SKILLS` and the tables built from them); adding a method
    is adding one record to :data:`METHOD_RECORDS`."""

    name: str
    fields: dict[str, Any]
    skills: tuple[str, ...]
    label: str
    """How tables and figures name it."""
    style: dict[str, str] | None = None
    """Plot colour and line style (matplotlib ``color``, ``ls``); None: the plot's own cycle."""
    ppo: dict[str, Any] = dataclasses.field(default_factory=dict)
    """PPO settings the method fixes (:class:`tsigl.rl.train.PPOConfig` fields)."""
    end_to_end: bool = False
    """Its policy outputs a joint-position target per hand joint (:mod:`tsigl.tasks.e2e`), not FTODG gains."""
    speed_factor: float = 1.0
    """Env-steps/s relative to TSIGL on the same task, for :mod:`tsigl.experiments.estimate`."""
    benched: bool = False
    """Whether ``tsigl bench cbf`` times its filter."""
    skill_fields: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    """TaskConfig fields it sets in one skill only, over :attr:`fields` (skill name -> fields)."""
    revision: int = 1
    """Which definition of the method this is: raised when what the method sets changes, so that runs
    and stress results, which record it, say which one they measured (a record without it means 1)."""


#: Every method (the paper's skill-2 ablation and end-to-end baselines, and ours), by name. The speed factors
#: are medians of the logged iterations of the paper-budget runs (96 envs, ``--threads 1``, a second run on
#: the other core): skill 2 soft1 441, soft2 461, soft3 463 against TSIGL 380 env-steps/s (the soft methods
#: skip the CBF QP); skill 3 e2e 352 and e2e-nograv 333 against TSIGL 379 (22 joint targets tracked by PD
#: torques, a longer observation). Colours after the paper's figures: TSIGL orange, the baselines in blues.
METHOD_RECORDS: dict[str, Method] = {m.name: m for m in (
    Method("tsigl", {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, "friction_mu": None}, SKILLS, "TSIGL",
           style={"color": "#e8590c", "ls": "-"}, benched=True),
    # our addition, not the paper's: TSIGL whose CBF also keeps each commanded tip force in a friction pyramid
    Method("tsigl-friction", {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, "friction_mu": FRICTION_MU},
           ("reposition", "reorient"), "TSIGL + friction rows (ours)", benched=True),
    # ours: TSIGL whose CBF also keeps every commanded tip force inside the friction cone, and above a normal
    # force, about the contact normal the fingertips measure (docs/findings/safe-filter.md)
    Method("tsigl-safe", {"use_cbf": True, "r_drop": 0.0, "band_penalty": 0.0, **SAFE_CONTACT, **SAFE_GRASPS},
           ("reposition", "reorient"), "TSIGL + contact-normal rows, goal ramp, grasp screen (ours)", benched=True,
           skill_fields=SAFE_STIFFNESS, revision=3),
    # soft1: the CBF replaced by a penalty on the force-band violation, and a drop penalty
    Method("soft1", {"use_cbf": False, "r_drop": SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
           ("reposition", "reorient"), "Soft 1 (penalty)", style={"color": "#1c3f94", "ls": "-"}, speed_factor=1.2,
           benched=True),
    # soft2: soft1 with r_drop three times larger
    Method("soft2", {"use_cbf": False, "r_drop": 3 * SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
           ("reposition", "reorient"), "Soft 2 (penalty, r_drop x3)", style={"color": "#4dabf7", "ls": "--"},
           speed_factor=1.2),
    # soft3: soft1 with a higher discount γ
    Method("soft3", {"use_cbf": False, "r_drop": SOFT_R_DROP, "band_penalty": SOFT_BAND_PENALTY},
           ("reposition", "reorient"), "Soft 3 (penalty, higher γ)", style={"color": "#6c8ebf", "ls": "-."},
           ppo={"gamma": 0.995}, speed_factor=1.2),
    # end-to-end: joint-position targets through a PD, no FTODG, no CBF; e2e-nograv with zero gravity
    Method("e2e", {"use_cbf": False, "r_drop": E2E_R_DROP, "band_penalty": 0.0}, ("reorient",),
           "End-to-end (joint targets)", style={"color": "#1c3f94", "ls": "-"}, end_to_end=True, speed_factor=0.9),
    Method("e2e-nograv", {"use_cbf": False, "r_drop": E2E_R_DROP, "band_penalty": 0.0}, ("reorient",),
           "End-to-end, zero gravity", style={"color": "#4dabf7", "ls": "--"}, end_to_end=True, speed_factor=0.9),
)}

#: Method name -> the TaskConfig fields it sets (from :data:`METHOD_RECORDS`, every contact/friction field
#: named, so that switching methods never leaves another method's rows on).
METHODS: dict[str, dict[str, Any]] = {n: dict(m.fields) for n, m in METHOD_RECORDS.items()}
for _fields in METHODS.values():  # only our tsigl variants turn the friction/contact rows and the physics rate on
    _fields.setdefault("friction_mu", None)
    _fields.setdefault("contact_mu", None)
    _fields.setdefault("cbf_rate", "control")
    _fields.setdefault("grasp_screen", False)
    for _name, _paper in PAPER_F_D_SCALES.items():
        _fields.setdefault(_name, _paper)
# a field some method sets in one skill must be one every method sets, so that switching methods resets it
# (with_method): add it above with its default before a Method's skill_fields name it
assert all(k in f for m in METHOD_RECORDS.values() for sf in m.skill_fields.values() for k in sf
           for f in METHODS.values()), "a Method's skill_fields name a field the other methods do not set"
#: Fields a method sets that a user may still set for any method (``--set``): which cached grasps the envs
#: start from is a choice of the task's grasp pool, not of the method's filter, and comparing methods on the
#: same grasps (or ``tsigl-safe`` on all of them) is how the screen's share is measured. Every other field
#: of :data:`METHODS` is the method's own and is refused.
USER_SETTABLE: tuple[str, ...] = ("grasp_screen",)
#: Methods whose policy outputs joint-position targets for all hand joints (:mod:`tsigl.tasks.e2e`).
END_TO_END_METHODS: tuple[str, ...] = tuple(n for n, m in METHOD_RECORDS.items() if m.end_to_end)
#: Skills each method fits: the soft methods need RL gains, the end-to-end ones the reorientation goal.
#: "tsigl" also fits skill 1 (FTODG with no gains, for evaluation and rendering); training needs gains.
METHOD_SKILLS: dict[str, tuple[str, ...]] = {n: m.skills for n, m in METHOD_RECORDS.items()}

#: Fixed gains of the "ftodg" baseline policy: action 0 = mid-range gains K_max / 2.
FTODG_BASELINE_ACTION: float = 0.0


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


def with_method(cfg: TaskConfig, method: str, per_skill: bool = True) -> TaskConfig:
    """``cfg`` with ``method`` and the fields it implies (see :data:`METHODS`); the method must fit the skill.
    ``per_skill=False`` leaves out the fields it sets in ``cfg``'s skill only (:attr:`Method.skill_fields`)."""
    check_method(method, cfg.skill)
    fields = method_fields(method, cfg.skill) if per_skill else METHODS[method]
    return dataclasses.replace(cfg, method=method, **fields)


def method_fields(method: str, skill: str) -> dict[str, Any]:
    """The TaskConfig fields ``method`` sets in ``skill``: :data:`METHODS`' and its skill's own."""
    return {**METHODS[method], **METHOD_RECORDS[method].skill_fields.get(skill, {})}


def method_revision(method: str) -> int:
    """The revision of ``method``'s definition that this code runs (:attr:`Method.revision`)."""
    check_method(method)
    return METHOD_RECORDS[method].revision
