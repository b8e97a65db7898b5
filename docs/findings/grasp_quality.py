"""How far each cached grasp's force is from its contact normals: ``python docs/findings/grasp_quality.py OBJECT ...``.

FTODG's stable-grasp term pushes each fingertip toward the virtual frame (the tips' centroid). Where the
contact normal the fingertip senses is θ away from that direction, the grasp force alone has a
tangential/normal ratio of tan θ, whatever gains the policy picks; at tan θ near the tips' friction
(1.0 ± 0.1, 0.7 at 3σ) the grasp is one transient away from slipping. Per distinct grasp of the object's
cache (skill 2's fingers, no randomization, after 4 control steps at mid gains), this prints θ per finger,
tan of the largest θ, and the thumb's THJ4 distance to its nearest joint limit. ``--grasp-version N``
picks the grasp layout (default: the current one; docs/findings/safe-filter.md's table is version 1's).
"""

from __future__ import annotations

import sys

import numpy as np

from tsigl.hand import constants as C
from tsigl.tasks.config import GRASP_VERSION
from tsigl.tasks.registry import make_task


def grasp_angles(obj: str, envs: int = 16, grasp_version: int = GRASP_VERSION) -> list[tuple[int, np.ndarray, float]]:
    """(grasp index, θ per finger in degrees, THJ4 margin in rad) per distinct grasp among ``envs`` envs."""
    task = make_task("skill2-reposition", n_envs=envs, threads=1, objects=(obj,), randomize=False, seed=3,
                     grasp_version=grasp_version)
    task.reset()
    for _ in range(4):
        task.step(np.zeros((envs, task.num_actions)))
    sim = task.sim
    r, tc = sim.readout(task.fingers), sim.tip_contacts(task.fingers)
    d = r.tips.mean(1)[:, None] - r.tips
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    theta = np.degrees(np.arccos(np.clip((d * tc.normal).sum(-1), -1.0, 1.0)))
    theta[~tc.touching] = np.nan
    j = list(C.HAND_JOINTS).index("THJ4")
    q = sim.qpos[:, sim.hand_qpos_adr][:, j]
    margin = np.minimum(q - sim.jnt_range[j, 0], sim.jnt_range[j, 1] - q)
    grasp = [int(np.flatnonzero((task.grasp_qpos == task.grasp_qpos[i]).all(1))[0]) for i in range(envs)]
    task.close()
    seen, out = set(), []
    for i in np.argsort(grasp, kind="stable"):
        if grasp[i] not in seen:
            seen.add(grasp[i])
            out.append((grasp[i], theta[i], float(margin[i])))
    return out


def main(args: list[str]) -> None:
    version = GRASP_VERSION
    if args[:1] == ["--grasp-version"]:
        if len(args) < 2 or not args[1].isdigit():
            raise SystemExit("--grasp-version needs a number")
        version, args = int(args[1]), args[2:]
    objects = args
    if not objects:
        raise SystemExit(__doc__.strip().splitlines()[0])
    print("| object | grasp | θ per finger (°) | tan θ_max | THJ4 margin (rad) |\n|---|---|---|---|---|")
    for obj in objects:
        for g, th, m in grasp_angles(obj, grasp_version=version):
            print(f"| {obj} | {g} | {', '.join(f'{t:.0f}' for t in th)} | {np.tan(np.radians(np.nanmax(th))):.2f} | "
                  f"{m:.3f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
