"""The paper's reported numbers, the targets of our experiments, each with where the paper states it.

Every table our experiments write puts these beside our own figures. Nothing here is a result of
ours: it is a transcription of the paper (``paper/tsigl-paper.tex``), so a reader can check each value
against its source. Figure numbers follow the order of the floats in the paper: Fig. 4 Skill 1,
Fig. 5 Skill 2 learning, Fig. 7 Skill 3 learning, Fig. 8 deployment, Fig. 9 step response; section
numbers are those of §4.2 "Results and Analysis".

``value`` is None where the paper gives no number (e.g. "diverges"); ``text`` is always the paper's
wording in short. ``at_steps`` is the training step (control steps per env, the paper's "steps") the
value is quoted at, where the paper says so.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperNumber:
    """One number (or qualitative statement) from the paper."""

    value: float | None
    """The number; None when the paper states no value."""
    text: str
    """What the paper says, in short (shown in the tables)."""
    source: str
    """Where the paper says it: section and figure/table."""
    unit: str = ""
    """Unit of ``value`` ("N", "mm", "" for counts)."""
    at_steps: int | None = None
    """Training step the value is quoted at (control steps per env), if any."""

    def cell(self) -> str:
        """The table cell: the paper's wording (which contains the number when there is one)."""
        return self.text


# ---- Skill 1 (§4.2.1, Fig. 4) ---------------------------------------------------------------------
GRASP_MAX_FORCE = PaperNumber(
    8.6, "held up to 8.6 N", "§4.2.1 ('slippage ... below 8.6 N'); Fig. 4(a) caption", unit="N")
GRASP_PULSE = PaperNumber(
    4.6, "4.6 N, 0.58-1.25 s: the cuboid returns close to its start",
    "§4.2.1 ('slowly move the objects back close to the originally stabilized position'); Fig. 4(b) caption",
    unit="N")

# ---- training comparisons: method -> (consecutive successes, drops during training) ---------------
#: Skill 2 ablation (δ 2.5 mm, T 4 s): §4.2.2 bullets and the drop table of Fig. 5(c).
ABLATION_SKILL2: dict[str, tuple[PaperNumber, PaperNumber]] = {
    "tsigl": (PaperNumber(44.0, "~39 at 8k steps, 44 at ~40k steps",
                          "§4.2.2 TSIGL bullet; Fig. 5(b) orange line", at_steps=40000),
              PaperNumber(0.0, "0", "§4.2.2 TSIGL bullet; Fig. 5(c) table")),
    "soft1": (PaperNumber(33.0, "~33, then diverges (~77 % of TSIGL)", "§4.2.2 Soft 1 bullet; Fig. 5(b)"),
              PaperNumber(738.0, "738", "Fig. 5(c) table")),
    "soft2": (PaperNumber(None, "diverges (like Soft 1)", "§4.2.2 Soft 2 bullet; Fig. 5(b)"),
              PaperNumber(467.0, "467", "Fig. 5(c) table")),
    "soft3": (PaperNumber(15.0, "~15 at the end (~35 % of TSIGL)", "§4.2.2 Soft 3 bullet; Fig. 5(b)",
                          at_steps=40000),
              PaperNumber(248.0, "248", "Fig. 5(c) table")),
}
#: the Skill 2 TSIGL figure at 8k steps, quoted separately in the same bullet
ABLATION_SKILL2_TSIGL_8K = PaperNumber(39.0, "~39 at 8k steps", "§4.2.2 TSIGL bullet; Fig. 5(b)", at_steps=8000)

#: Skill 3 vs end-to-end (δ 0.1 rad, T 4 s): §4.2.3 bullets and the drop table of Fig. 7(b).
E2E_SKILL3: dict[str, tuple[PaperNumber, PaperNumber]] = {
    "tsigl": (PaperNumber(42.0, "> 42 after 25k steps", "§4.2.3 TSIGL bullet; Fig. 7(b)", at_steps=25000),
              PaperNumber(0.0, "0", "§4.2.3 TSIGL bullet; Fig. 7(b) table")),
    "e2e": (PaperNumber(0.8, "0.8", "§4.2.3 end-to-end bullet; Fig. 7(b) dark blue line"),
            PaperNumber(3138.0, "3138", "Fig. 7(b) table")),
    "e2e-nograv": (PaperNumber(2.1, "~2.1", "§4.2.3 end-to-end bullet; Fig. 7(b) light blue line"),
                   PaperNumber(1282.0, "1282", "Fig. 7(b) table")),
}

#: the simplified Skill 3 (δ 0.4 rad, T 5 s): §4.2.3 "Simplified task" bullet and Fig. 7(c).
E2E_SKILL3_EASY: dict[str, tuple[PaperNumber, PaperNumber]] = {
    "tsigl": (PaperNumber(50.0, "always 50 (the cap): episodes reset only at 50 successes",
                          "§4.2.3 simplified-task bullet; Fig. 7(c) orange markers"),
              PaperNumber(0.0, "0", "Fig. 7(c) table")),
    "e2e": (PaperNumber(8.0, "~8 after 9000 steps", "§4.2.3 simplified-task bullet; Fig. 7(c)", at_steps=9000),
            PaperNumber(12317.0, "12317", "Fig. 7(c) table")),
    "e2e-nograv": (PaperNumber(22.0, "~22 (2.5x fewer drops)", "§4.2.3 simplified-task bullet; Fig. 7(c)"),
                   PaperNumber(4880.0, "4880", "Fig. 7(c) table")),
}

TRAINING: dict[str, dict[str, tuple[PaperNumber, PaperNumber]]] = {
    "ablation-skill2": ABLATION_SKILL2,
    "e2e-skill3": E2E_SKILL3,
    "e2e-skill3-easy": E2E_SKILL3_EASY,
}

# ---- deployment (§4.2.4, Fig. 8): mean consecutive successes at the first reset of 96 envs -------
DEPLOY_OBJECTS: tuple[str, ...] = ("tuna_can", "spam_can", "triangular_prism", "mustard_bottle")
_DEPLOY_VALUES = {
    ("skill2", "ftodg"): (20.3, 18.0, 18.1, 14.3),
    ("skill2", "tsigl"): (48.3, 41.5, 43.4, 36.5),
    ("skill3", "ftodg"): (23.6, 25.2, 18.5, 33.3),
    ("skill3", "tsigl"): (42.6, 39.2, 33.4, 46.4),
}
DEPLOY: dict[tuple[str, str, str], PaperNumber] = {
    (skill, policy, obj): PaperNumber(v, f"{v}", f"Fig. 8 table, {skill.replace('skill', 'Skill ')}, "
                                                  f"{'FTODG' if policy == 'ftodg' else 'TSIGL'} row, ({'abcd'[i]}) {obj}")
    for (skill, policy), vals in _DEPLOY_VALUES.items() for i, (obj, v) in enumerate(zip(DEPLOY_OBJECTS, vals))
}
DEPLOY_GAIN = {
    "skill2": PaperNumber(None, "+130 to +155 %", "§4.2.4 ('increase from 130 to 155 %')"),
    "skill3": PaperNumber(None, "+39 to +81 %", "§4.2.4 ('increase from 39 to 81 %')"),
}

# ---- step response (§4.2.4, Fig. 9) ---------------------------------------------------------------
STEP_RESPONSE = PaperNumber(None, "TSIGL more accurate than FTODG (a plot, no numbers)",
                            "§4.2.4 last paragraph; Fig. 9")


def training_numbers(experiment: str, method: str) -> tuple[PaperNumber | None, PaperNumber | None]:
    """(successes, drops) the paper reports for ``method`` in ``experiment``; (None, None) if none."""
    return TRAINING.get(experiment, {}).get(method, (None, None))
