"""How much friction the real contacts use along a workspace ramp, against what the static model commands.

    python docs/findings/edge_contact_use.py --object spam_can --direction=-y [--method tsigl] [--task T]

It runs ``tsigl workspace``'s ramp (K_max, one env per cached grasp, the goal moving slowly along one
direction) and after every control step reads, per env and finger, from the simulator's own contact forces
(``mj_contactForce``, as the drop forensics do): the real contact's tangential/(μ normal) ratio, and the same
ratio of the tip force that the filter's static model (14) gives for the torques applied, ``(Jᵀ)⁺ u``,
about the real contact normal; also of that model with MuJoCo's passive joint torques (springs, damping)
added, and with the bias forces (gravity, Coriolis) taken off as well. It prints their medians over the envs
in bins of the goal's distance from the reset pose (mm or rad). Ratios are of the object's real friction
(1.0 nominal): 1 is the edge of the real cone. The figures are quoted in safe-filter.md.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

BINS_MM = (0, 1, 2, 4, 6, 8, 10, 14, 18, 30)
MODELS = ("command", "+passive", "+passive-bias")


def contact_use(task: str, obj: str, method: str, direction: str, distance: float | None = None) -> dict:
    """Per control step and env: the goal's displacement along ``direction`` and, per finger, the real
    contact's friction use and the static model's (the three :data:`MODELS`) about the real normal."""
    import tsigl.tasks.base as base
    from tsigl.control.cbf import static_tip_forces
    from tsigl.experiments import forensics
    from tsigl.experiments.workspace import workspace

    steps: list[dict] = []
    original = base.Task.step
    recorder: dict = {}

    def ratios(rec, model, d, tb, f_tip, d_vf):
        r = forensics.contact_record(1, len(rec.fingers))
        rec._read_contacts(model, d, tb, r, 0, f_tip, d_vf)
        return r

    def step(self, actions):
        x_d = self.x_d.copy()  # the ramp's goal: after a step the task may have drawn its own next goal
        out = original(self, actions)
        if recorder.get("task") is not self:
            recorder["task"], recorder["rec"] = self, forensics.DropRecorder(self, 1)
            recorder["rec"].close()  # its tables and readers only: no hooks on the simulator
        rec = recorder["rec"]
        real, model_use = [], {m: [] for m in MODELS}
        for i in range(self.n):
            model, d = self.sim.models[i], self.sim.data(i)
            tb = rec._tables_for(model)
            hs = rec._hand_state(model, d, tb)
            d_vf = hs.tips[0].mean(0) - hs.tips[0]
            d_vf /= np.linalg.norm(d_vf, axis=-1, keepdims=True)
            u = {"command": d.ctrl[tb["act"]], "+passive": d.ctrl[tb["act"]] + d.qfrc_passive[tb["dof"]]}
            u["+passive-bias"] = u["+passive"] - d.qfrc_bias[tb["dof"]]
            for m in MODELS:
                r = ratios(rec, model, d, tb, static_tip_forces(hs.J, (u[m] * tb["mask"])[None])[0], d_vf)
                model_use[m].append(r["cmd_ratio"][0].copy())
            real.append(r["ratio"][0].copy())
        steps.append({"x_d": x_d, "real": np.array(real),
                      **{m: np.array(v) for m, v in model_use.items()}})
        return out

    base.Task.step = step
    try:
        kw = {} if distance is None else {"distance": distance}
        res = workspace(task, objects=(obj,), method=method, action=1.0, directions=(direction,), **kw)
    finally:
        base.Task.step = original
    axis = "xyz".index(direction[1])
    sign = 1.0 if direction[0] == "+" else -1.0
    x0 = steps[0]["x_d"]
    disp = np.array([sign * (s["x_d"][:, axis] - x0[:, axis]) * 1000.0 for s in steps])  # (T, N) mm
    return {"disp_mm": disp, "real": np.array([s["real"] for s in steps]),
            **{m: np.array([s[m] for s in steps]) for m in MODELS},
            "reach_mm": res["objects"][obj]["summary"][direction]["median_reach"],
            "fingers": list(recorder["rec"].fingers)}


def table(use: dict) -> str:
    """Markdown: per bin of the goal's displacement, the median ratio per finger, real and modelled."""
    f = use["fingers"]
    lines = [f"median over envs, per finger ({', '.join(f)}); reach {use['reach_mm']:.1f} mm", "",
             "| goal, mm | real | " + " | ".join(MODELS) + " |", "|---|---|" + "---|" * len(MODELS)]
    for lo, hi in zip(BINS_MM[:-1], BINS_MM[1:]):
        sel = (use["disp_mm"] >= lo) & (use["disp_mm"] < hi)
        if not sel.any():
            continue
        cells = [use["real"][sel]] + [np.minimum(use[m][sel], 9.0) for m in MODELS]
        lines.append(f"| {lo}-{hi} | " + " | ".join(" / ".join(f"{v:.2f}" for v in np.median(c, 0)) for c in cells)
                     + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="skill2-reposition")
    p.add_argument("--object", required=True)
    p.add_argument("--method", default="tsigl")
    p.add_argument("--direction", default="-y", help="+x, -x, +y, -y, +z or -z")
    a = p.parse_args(argv)
    try:
        if a.task != "skill2-reposition":
            raise ValueError("only skill2-reposition: the bins are of the goal's distance in mm")
        if a.direction not in ("+x", "-x", "+y", "-y", "+z", "-z"):
            raise ValueError(f"unknown direction {a.direction!r}; valid: +x, -x, +y, -y, +z, -z")
        print(table(contact_use(a.task, a.object, a.method, a.direction)))
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
