"""The "grasp" kind (grasp-force): Skill 1 on every object, no training; the slip-force and pulse tables.

Each object's result (:func:`tsigl.experiments.grasp_test.run`) is cached in ``data/grasp/`` with the
:class:`~tsigl.experiments.grasp_test.GraspTestConfig` that produced it, and redone only when that changes.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from tsigl.experiments import paper
from tsigl.experiments.files import _jsonable, _write_csv, _write_json
from tsigl.experiments.plan import Plan
from tsigl.experiments.tables import _fmt


def _grasp_file(p: Plan, obj: str) -> Path:
    return p.out / "data" / "grasp" / f"{obj}.json"


def _grasp_cached(p: Plan, obj: str, g) -> bool:
    f = _grasp_file(p, obj)
    return f.exists() and json.loads(f.read_text()).get("config") == _jsonable(dataclasses.asdict(g))


def _do_grasp(p: Plan, bar) -> tuple[list[dict], dict]:
    from tsigl.experiments import grasp_test
    from tsigl.viz.plots import plot_pulse_grid, plot_slip_forces

    g = p.config.grasp or grasp_test.GraspTestConfig()
    res = {}
    for obj in p.objects:
        if bar is not None:
            bar.set_description(f"grasp-force: {obj}")
        if not _grasp_cached(p, obj, g):
            t0 = time.time()
            r = grasp_test.run([obj], g)[obj]
            _write_json(_grasp_file(p, obj), {"config": dataclasses.asdict(g), "result": r, "wall_s": time.time() - t0})
        res[obj] = json.loads(_grasp_file(p, obj).read_text())["result"]
        if bar is not None:
            bar.update(1)
    out = p.out
    csv_rows = []
    for obj, r in res.items():
        for d, f in r["slip_force_by_direction_n"].items():
            csv_rows.append({"object": obj, "direction": d, "slip_force_n": f,
                             "held_to_ramp_max": f is None, "pulse_peak_mm": r["peak_by_direction_mm"][d],
                             "pulse_return_error_mm": r["return_error_by_direction_mm"][d],
                             "dropped_in_pulse": d in r["dropped_in_pulse"]})
    _write_csv(out / "data" / "grasp_force.csv", csv_rows)
    plot_slip_forces(res, out / "slip_force.png", paper_n=paper.GRASP_MAX_FORCE.value, ramp_max_n=g.ramp_max_n)
    plot_pulse_grid(res, g, out / "pulse.png")
    rows = []
    for obj, r in res.items():
        ret = r["return_error_mm"]
        rows.append([obj, _fmt(r["max_force_n"], 2), _fmt(r["max_force_best_direction_n"], 2)
                     + (" (held to ramp end)" if r["held_to_ramp_max"] else ""), paper.GRASP_MAX_FORCE.cell(),
                     _fmt(r["peak_displacement_mm"], 2),
                     _fmt(ret, 2) if ret is not None else f"dropped in {', '.join(r['dropped_in_pulse'])}",
                     paper.GRASP_PULSE.cell() if obj == "cuboid" else "—"])
    table = {"title": "Skill 1: external force the grasp withstands, and the 4.6 N pulse",
             "columns": ["object", "slip force, worst direction (N)", "slip force, best direction (N)",
                         "paper", f"{g.pulse_n} N pulse: peak displacement (mm)",
                         f"return error {g.return_after} s after (mm)", "paper (pulse)"],
             "rows": rows,
             "notes": [f"Ramp from {g.ramp_start_n} N at {g.ramp_rate} N/s up to {g.ramp_max_n} N along ±x, ±y, ±z; "
                       f"slip = more than {g.slip_mm} mm relative to the tip centroid. f_d = {g.f_d} N/m, "
                       f"C = {g.damping}, joint springs {g.joint_stiffness} N·m/rad, weight feed-forward "
                       f"{'on (our addition)' if g.weight_feedforward else 'off'}.",
                       f"Paper: {paper.GRASP_MAX_FORCE.source}; {paper.GRASP_PULSE.source}."]}
    head = [{"what": f"Skill 1 slip force (worst direction), {obj}", "ours": f"{_fmt(r['max_force_n'], 2)} N",
             "paper": paper.GRASP_MAX_FORCE.cell(), "source": paper.GRASP_MAX_FORCE.source} for obj, r in res.items()]
    summary = {"tables": [table], "headline": head,
               "figures": [{"file": "slip_force.png", "caption": "Slip force per object (paper Fig. 4(a))."},
                           {"file": "pulse.png", "caption": f"Displacement under the {g.pulse_n} N pulse "
                                                            f"(paper Fig. 4(b), the cuboid)."}],
               "data": ["data/grasp_force.csv"] + [f"data/grasp/{o}.json" for o in res],
               "results": {o: {k: v for k, v in r.items() if k != "trace"} for o, r in res.items()},
               "paper": {"max_force": dataclasses.asdict(paper.GRASP_MAX_FORCE),
                         "pulse": dataclasses.asdict(paper.GRASP_PULSE)}}
    return csv_rows, summary

