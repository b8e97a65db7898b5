"""The search that chose grasp version 2's layout (docs/findings/workspace.md#grasps-with-room-to-move).

One candidate layout per call: the approach direction of each finger in the VF plane, the grasp centre's
offset and the pre-shape's pull to mid-range. It generates the grasps of that layout into a temporary
cache and measures their workspace with ``tsigl.experiments.workspace`` (K_max through ``tsigl``, the
goal ramped along each signed axis), then prints one JSON line: per object the median reach per direction,
the number of grasps, how many grasps a hand geom other than the grasping fingertips touches, and the
joints within 5 % of their range of a limit (grasps each).

    python docs/findings/grasp_layout_search.py --angles 90,230,310 --offset 0,0.015,-0.015 --mid 0.2 \\
        --objects train,eval

A research probe: it replaces version 2's layout in this process only (``LAYOUTS[2]``), so what it
measures is what the package would do with that layout; the package's own files are not touched.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import tempfile
import time

FINGER_SETS = {3: ("th", "ff", "mf"), 4: ("th", "ff", "mf", "rf")}


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    vals = tuple(float(v) for v in text.split(","))
    if len(vals) != n:
        raise SystemExit(f"{what} needs {n} comma-separated numbers, got {text!r}")
    return vals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--angles", required=True, help="approach angle per finger, degrees (th, ff, mf[, rf])")
    ap.add_argument("--offset", default="0,0,0", help="grasp centre offset from GRASP_CENTRE, m")
    ap.add_argument("--mid", type=float, default=0.2, help="pre-shape pull to mid-range (0 = none)")
    ap.add_argument("--objects", default="cube")
    ap.add_argument("--count", type=int, default=8, help="grasps per object")
    args = ap.parse_args()
    angles = tuple(float(v) for v in args.angles.split(","))
    if len(angles) not in FINGER_SETS:
        raise SystemExit(f"--angles needs 3 or 4 numbers, got {args.angles!r}")
    fingers = FINGER_SETS[len(angles)]
    offset = _floats(args.offset, 3, "--offset")
    os.environ["TSIGL_CACHE"] = tempfile.mkdtemp(prefix="tsigl-layout-")

    import mujoco
    import numpy as np

    import tsigl.experiments.workspace as W
    import tsigl.tasks.grasp_screen as S
    import tsigl.tasks.grasps as G
    from tsigl.hand import constants as C
    from tsigl.objects import resolve_objects

    G.PACKAGED_DIR = pathlib.Path("/nonexistent")  # generate, never read the package's grasps
    base = G.LAYOUTS[2]
    G.LAYOUTS[2] = dataclasses.replace(
        base, centre_offset={**base.centre_offset, fingers: offset},
        finger_angles={**base.finger_angles, fingers: dict(zip(fingers, angles))},
        object_finger_angles={k: v for k, v in base.object_finger_angles.items() if k[1] != fingers}, mid_range=args.mid)
    make = G.load_or_make_grasps

    def grasps(name, f=fingers, cfg=None, hand=G.HandConfig(), version=2):
        return make(name, f, cfg or G.GraspConfig(fingers=tuple(f), count=args.count), hand)

    G.load_or_make_grasps = S.load_or_make_grasps = W.load_or_make_grasps = grasps
    names = resolve_objects(args.objects)
    t0 = time.time()
    for o in names:
        grasps(o)
    t1 = time.time()
    task = "skill2-reposition" if len(fingers) == 3 else "skill3-reorient"
    res = W.workspace(task, objects=names, threads=1)
    out = {"angles": angles, "offset": offset, "mid": args.mid, "grasp_s": round(t1 - t0, 1),
           "workspace_s": round(time.time() - t1, 1), "unit": res["unit"], "objects": {}}
    for o in names:
        r = res["objects"][o]
        row = {d: round(float(np.median([g["directions"][d]["reach"] for g in r["grasps"]])), 3)
               for d in res["directions"]}
        gs = grasps(o)
        touching, near = 0, {}
        for m, q in zip(gs.models(), gs.qpos):
            data = mujoco.MjData(m)
            data.qpos[:] = q
            mujoco.mj_forward(m, data)
            obj = m.geom(C.OBJECT_GEOM).id
            tips = {m.geom(C.DISTAL_GEOMS[f]).id for f in fingers}
            others = [c for c in data.contact[:data.ncon] if obj in (c.geom1, c.geom2)
                      and (c.geom2 if c.geom1 == obj else c.geom1) not in tips and c.dist < 0.001]
            touching += bool(others)
            for f in fingers:
                for j in C.FINGER_JOINTS[f]:
                    jnt = m.joint(C.PREFIX + j)
                    lo, hi = jnt.range
                    v = q[jnt.qposadr[0]]
                    if min(v - lo, hi - v) / (hi - lo) < 0.05:
                        near[j] = near.get(j, 0) + 1
        out["objects"][o] = {"median_reach": row, "grasps": len(gs), "other_geoms_touching": touching,
                             "joints_near_a_limit": near}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
