"""Reuse FTODG and the CBF gain filter on your own hand, with numpy only (no MuJoCo, no RL).

The hand here is made up: three fingers on a flat palm, each a spatial chain of 3 revolute joints (a
yaw joint about the palm normal, then two flexion joints), with forward kinematics and the analytic
translational Jacobian written below. A sphere is held above the palm; the fingertips are put on its
surface by inverse kinematics. From these readouts and a goal position x_d for the object the script

1. builds the :class:`~tsigl.control.ftodg.HandState` and the gain-free FTODG terms,
2. draws policy gains K_RL in [0, K_max] (plus deliberately unsafe extremes),
3. filters them with the CBF QP so every finger's predicted grasp force stays in [f_min, f_max],
4. applies FTODG with the filtered gains and returns the joint torques of every finger.

Only ``tsigl.control`` is imported, the same calls the simulator task makes (``tsigl.tasks.base``):
``ftodg_terms`` -> ``CBFFilter`` -> ``ftodg_apply``. To port it, replace the kinematics with your hand's.

    .venv/bin/python examples/own_hand.py [--envs 8] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from tsigl.control.cbf import CBFConfig, CBFFilter
from tsigl.control.ftodg import FTODGConfig, HandState, ftodg_apply, ftodg_terms

# ---- the hand ---------------------------------------------------------------------------------------
# The finger names label the finger axis (index 0, 1, 2 of every array); any distinct names do. The thumb
# comes first by convention. R_VF is built from the tips of vf_frame_fingers (x1, x2, x3), which a hand
# with its own names must name: (index, middle, thumb), the triple tsigl uses on the Shadow Hand.
FINGERS: tuple[str, ...] = ("thumb", "index", "middle")
VF_FRAME_FINGERS: tuple[str, str, str] = ("index", "middle", "thumb")
#: Azimuth of each finger's base on the palm, rad (120° apart: the thumb opposes the two fingers).
BASE_AZIMUTH = np.radians([-90.0, 30.0, 150.0])
BASE_RADIUS = 0.06  #: distance of the finger bases from the palm centre, m (palm in the plane z = 0)
#: Link lengths (proximal, distal) per finger, m; the thumb is shorter and stouter.
LINKS = np.array([[0.055, 0.045], [0.060, 0.040], [0.060, 0.040]])
BASES = BASE_RADIUS * np.stack([np.cos(BASE_AZIMUTH), np.sin(BASE_AZIMUTH), np.zeros(3)], axis=-1)  # (F, 3)
YAW0 = BASE_AZIMUTH + np.pi  #: each finger's yaw at q1 = 0 points toward the palm centre

# ---- the object and the controller ------------------------------------------------------------------
OBJECT_CENTRE = np.array([0.0, 0.0, 0.08])  #: nominal sphere centre, m
OBJECT_RADIUS = 0.03  #: m; with f_d = 200 N/m each finger squeezes with about f_d × radius = 6 N
FTODG_CONFIG = FTODGConfig(fingers=FINGERS, vf_frame_fingers=VF_FRAME_FINGERS, f_d=200.0, damping=0.02,
                           sense_object_position=True)
# the band around the ~6 N squeeze, and K_max = 1000 N/m: 1.5 cm of goal error then asks for up to 15 N per
# axis, enough to squeeze a finger past f_max or pull it off the object (below f_min) without the filter
CBF_CONFIG = CBFConfig(skill="reposition", f_min=2.0, f_max=10.0, k_max=1000.0)


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Fingertip positions, world frame: q (N, F, 3) rad -> (N, F, 3) m.

    Joint 1 turns the finger's plane about +z (yaw ``YAW0 + q1``); in that plane the two links make the
    angles ``q2`` and ``q2 + q3`` with the horizontal (toward the palm centre).
    """
    yaw = YAW0 + q[..., 0]
    l1, l2 = LINKS[:, 0], LINKS[:, 1]
    reach = l1 * np.cos(q[..., 1]) + l2 * np.cos(q[..., 1] + q[..., 2])  # horizontal, along the yaw
    height = l1 * np.sin(q[..., 1]) + l2 * np.sin(q[..., 1] + q[..., 2])
    return BASES + np.stack([reach * np.cos(yaw), reach * np.sin(yaw), height], axis=-1)


def jacobian(q: np.ndarray) -> np.ndarray:
    """Analytic translational Jacobian d tip / d q of every finger: q (N, F, 3) -> (N, F, 3, 3) m/rad."""
    yaw = YAW0 + q[..., 0]
    cy, sy = np.cos(yaw), np.sin(yaw)
    l1, l2 = LINKS[:, 0], LINKS[:, 1]
    s2, c2 = np.sin(q[..., 1]), np.cos(q[..., 1])
    s23, c23 = np.sin(q[..., 1] + q[..., 2]), np.cos(q[..., 1] + q[..., 2])
    reach = l1 * c2 + l2 * c23
    d_reach2, d_reach3 = -l1 * s2 - l2 * s23, -l2 * s23  # d reach / d q2, d q3
    col1 = np.stack([-reach * sy, reach * cy, np.zeros_like(reach)], axis=-1)
    col2 = np.stack([d_reach2 * cy, d_reach2 * sy, l1 * c2 + l2 * c23], axis=-1)
    col3 = np.stack([d_reach3 * cy, d_reach3 * sy, l2 * c23], axis=-1)
    return np.stack([col1, col2, col3], axis=-1)  # columns = joints


def inverse_kinematics(tips: np.ndarray) -> np.ndarray:
    """Joint angles that put the tips at ``tips`` (N, F, 3), elbow bent toward the object -> (N, F, 3)."""
    rel = tips - BASES
    yaw = np.arctan2(rel[..., 1], rel[..., 0])
    q1 = np.angle(np.exp(1j * (yaw - YAW0)))  # wrapped to (-pi, pi]
    reach, height = np.hypot(rel[..., 0], rel[..., 1]), rel[..., 2]
    l1, l2 = LINKS[:, 0], LINKS[:, 1]
    c3 = (reach**2 + height**2 - l1**2 - l2**2) / (2 * l1 * l2)
    if np.any(np.abs(c3) > 1):
        raise ValueError("a contact point is out of a finger's reach")
    q3 = -np.arccos(c3)
    q2 = np.arctan2(height, reach) - np.arctan2(l2 * np.sin(q3), l1 + l2 * np.cos(q3))
    return np.stack([q1, q2, q3], axis=-1)


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: unit axes (N, 3), angles (N,) -> (N, 3, 3)."""
    K = np.zeros(axis.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    K -= np.swapaxes(K, -1, -2)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * K @ K


def _check_int(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def run(n_envs: int = 8, seed: int = 0) -> dict:
    """One control step of FTODG + CBF on ``n_envs`` made-up grasps of the sphere; returns every array.

    Keys: ``q, qd, tips, J`` (hand readouts), ``x_obj, R_obj, x_d`` (object and goal), ``K_RL, K, eps``
    (policy and filtered gains (N, F, 3) N/m, slack (N,) N), ``force_before, force_after`` (N, F) the
    predicted projected grasp force of every finger at K_RL and at K, N, ``f_min, f_max`` (F,) the band,
    ``k_max`` (3,), ``torques`` (N, F, 3) N·m, and the objects ``state, terms, cbf, ftodg``.
    """
    n_envs, seed = _check_int("n_envs", n_envs, 1), _check_int("seed", seed, 0)
    rng = np.random.default_rng(seed)
    N, F = n_envs, len(FINGERS)

    # Readouts. The object sits near its nominal pose; every tip touches its surface near the equator,
    # in front of its own finger (azimuth and latitude jittered so that no two envs are alike).
    x_obj = OBJECT_CENTRE + rng.uniform(-0.005, 0.005, (N, 3))
    axis = rng.normal(size=(N, 3))
    R_obj = _rotation(axis / np.linalg.norm(axis, axis=1, keepdims=True), rng.uniform(0, 0.3, N))
    azimuth = BASE_AZIMUTH + rng.uniform(-0.15, 0.15, (N, F))
    latitude = rng.uniform(-0.25, 0.25, (N, F))
    normal = np.stack([np.cos(latitude) * np.cos(azimuth), np.cos(latitude) * np.sin(azimuth),
                       np.sin(latitude)], axis=-1)
    tips = x_obj[:, None, :] + OBJECT_RADIUS * normal
    q = inverse_kinematics(tips)
    qd = rng.normal(scale=0.2, size=(N, F, 3))  # the fingers are moving a little, rad/s

    # Every finger has 3 joints, so nothing is padded (joint_mask all True). A hand with a 2- and a 4-joint
    # finger would use n = 4, zero the absent Jacobian columns and mark them False in joint_mask.
    # obj_rot is only read by the reorientation skill with sense_object_orientation; it is here as a readout.
    state = HandState(tips=tips, J=jacobian(q), qd=qd, joint_mask=np.ones((F, 3), dtype=bool),
                      obj_pos=x_obj, obj_rot=R_obj)

    # Goal: move the object 0.8-1.5 cm, mostly sideways (where the band bites: the contacts are near the
    # equator, so a vertical push hardly changes the squeeze). sense_object_position makes e_pos = x_d - x_obj.
    direction = rng.normal(size=(N, 3)) * [1.0, 1.0, 0.3]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    x_d = x_obj + rng.uniform(0.008, 0.015, (N, 1)) * direction
    terms = ftodg_terms(state, FTODG_CONFIG, x_d=x_d)  # gain-free: X_VF, l_n, u_stable, e_pos

    # Policy gains: uniform in [0, K_max], with two deliberately unsafe extremes: env 0 at K_max on every
    # axis, env 1 at K_max on the axes where e_pos points toward the thumb's grasp direction and 0 elsewhere
    # (every such axis pulls the thumb off the object).
    k_max = CBF_CONFIG.k_upper  # (G,) = (3,) resolved K_max
    K_RL = rng.uniform(0.0, 1.0, (N, F, 3)) * k_max
    K_RL[0] = k_max
    if N > 1:
        K_RL[1] = np.where(terms.e_pos[1] * terms.l_n[1, 0] < 0, k_max, 0.0)

    # The filter: minimal change of K_RL (weighted by 1/K_max²) so that a_i·k_i + b_i lies in the band;
    # ε > 0 only where the band cannot be met inside [K_min, K_max].
    cbf = CBFFilter(CBF_CONFIG, FTODG_CONFIG)(K_RL, state, terms)
    ftodg = ftodg_apply(state, terms, P=cbf.K)  # eq. (3) with the filtered reposition gains

    f_min, f_max = CBF_CONFIG.force_bounds(F)
    return {
        "q": q, "qd": qd, "tips": tips, "J": state.J, "x_obj": x_obj, "R_obj": R_obj, "x_d": x_d,
        "K_RL": K_RL, "K": cbf.K, "eps": cbf.eps,
        "force_before": cbf.h_min_before + f_min, "force_after": cbf.h_min_after + f_min,
        "f_min": f_min, "f_max": f_max, "k_max": k_max, "torques": ftodg.u,
        "state": state, "terms": terms, "cbf": cbf, "ftodg": ftodg,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=8, help="number of grasps (environments), >= 1 (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="random seed, >= 0 (default 0)")
    args = ap.parse_args(argv)
    try:
        out = run(n_envs=args.envs, seed=args.seed)
    except ValueError as exc:
        sys.exit(f"own_hand.py: error: {exc}")
    f_min, f_max = out["f_min"][0], out["f_max"][0]
    before, after = out["force_before"], out["force_after"]
    outside = (before < out["f_min"]) | (before > out["f_max"])
    print(f"{len(before)} envs x {len(FINGERS)} fingers {FINGERS}, band [{f_min:g}, {f_max:g}] N, "
          f"K_max {out['k_max'][0]:g} N/m")
    print(f"K_RL outside the band: {outside.sum()} of {outside.size} fingers; "
          f"gains changed in {out['cbf'].changed.sum()} envs; max slack eps {out['eps'].max():.3g} N")
    print("env  finger  force at K_RL (N)  force at K (N)  |K - K_RL| (N/m)  torques (N·m)")
    for n in range(len(before)):
        for i, name in enumerate(FINGERS):
            dk = np.linalg.norm(out["K"][n, i] - out["K_RL"][n, i])
            tau = " ".join(f"{t:+.4f}" for t in out["torques"][n, i])
            print(f"{n:3d}  {name:>6}  {before[n, i]:17.2f}  {after[n, i]:14.2f}  {dk:16.1f}  {tau}")


if __name__ == "__main__":
    main()
