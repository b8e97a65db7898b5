"""Build the torque-controlled, fully actuated Shadow Hand from the gymnasium-robotics MJCF.

The model files stay inside the installed ``gymnasium-robotics`` wheel (their LICENSE.md lives there
too); this module loads them with :class:`mujoco.MjSpec` and edits them in memory:

* the 20 position actuators and all fixed (coupling) tendons are deleted;
* one ``motor`` per hand joint is added (22 in all), with the original force ranges as torque limits;
* the wrist joints are removed, so the palm is welded to the forearm;
* the 1 mm ``robot0:V_*`` boxes that keep collisions on (a bug of the original file: ``V_thbase`` sits
  inside the palm and makes THJ4 chatter under torque control) are made non-colliding;
* the contact settings under which a fingertip grasp holds (elliptic cone, impratio, noslip, finger
  gravity compensation; measured: the original pyramidal cone drops a 50 g grasp in 2.4 s) are applied,
  each from a documented :class:`HandConfig` field.

In this model the palm faces +z, so gravity "away from the palm" is +9.81 z.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tsigl.hand import constants as C
from tsigl.hand.description import HandDescription

#: Direction the palm faces (palm -> grasped object), world frame.
PALM_NORMAL = np.array([0.0, 0.0, 1.0])


def assets_dir() -> Path:
    """Folder of the Shadow Hand MJCF inside the installed gymnasium-robotics package."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or spec.origin is None:
        raise RuntimeError("gymnasium-robotics is not installed; run `make test` or `pip install -e .`")
    path = Path(spec.origin).parent / "envs" / "assets" / "hand"
    if not (path / "robot.xml").exists():
        raise RuntimeError(f"Shadow Hand model not found at {path}; gymnasium-robotics layout changed?")
    return path


@dataclass(frozen=True)
class HandConfig:
    """Physics settings of the hand model. Defaults: the settings measured to hold a 50 g three-finger grasp
    under gravity."""

    gravity: tuple[float, float, float] = (0.0, 0.0, 9.81)
    """World gravity (m/s²). +z points away from the palm; (0, 0, 0) gives zero gravity."""
    timestep: float = 0.002
    """Physics step (s); the original model's 2 ms."""
    iterations: int = 20
    """Constraint solver iterations (the original model's 20)."""
    cone: str = "elliptic"
    """Friction cone, "elliptic" or "pyramidal". Pyramidal (the original) drops a 50 g grasp in 2.4 s."""
    impratio: float = 100.0
    """Frictional-to-normal impedance ratio; 100 stops most fingertip slip (original: 1)."""
    noslip_iterations: int = 10
    """Noslip post-solver iterations; 10 removes the residual creep (costs ~40 % speed). 0 turns it off."""
    finger_gravcomp: bool = True
    """Compensate gravity on the finger links (gravcomp = 1), as a torque-controlled hand's firmware does."""
    fix_thumb_collision_bug: bool = True
    """Disable collisions of the ``robot0:V_*`` geoms; ``V_thbase`` sits inside the palm and makes THJ4 chatter."""
    integrator: str = "Euler"
    """MuJoCo integrator name: "Euler", "implicitfast" or "implicit" (RK4 cannot be split into step1/step2)."""
    tip_condim: int = 4
    """Contact dimensionality of the distal geoms (4: with torsional friction; 3 measured worse)."""

    def __post_init__(self) -> None:
        if len(self.gravity) != 3 or not all(math.isfinite(g) for g in self.gravity):
            raise ValueError(f"gravity must be 3 finite numbers, got {self.gravity}")
        if not (self.timestep > 0 and math.isfinite(self.timestep)):
            raise ValueError(f"timestep must be positive, got {self.timestep}")
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if not self.impratio >= 1:
            raise ValueError(f"impratio must be >= 1, got {self.impratio}")
        if self.noslip_iterations < 0:
            raise ValueError(f"noslip_iterations must be >= 0, got {self.noslip_iterations}")
        if self.integrator not in ("Euler", "implicitfast", "implicit"):
            raise ValueError(f"integrator must be Euler, implicitfast or implicit, got {self.integrator!r}")
        if self.tip_condim not in (1, 3, 4, 6):
            raise ValueError(f"tip_condim must be 1, 3, 4 or 6, got {self.tip_condim}")

    def replace(self, **changes) -> HandConfig:
        return dataclasses.replace(self, **changes)


def build_shadow_spec(cfg: HandConfig, hand: HandDescription) -> mujoco.MjSpec:
    """The edited Shadow Hand (``hand``, its description) as an :class:`mujoco.MjSpec`, with no object yet (see
    the module docstring)."""
    spec = mujoco.MjSpec.from_file(str(assets_dir() / "manipulate_block.xml"))
    # The block scene brings a floor, the block and its target; tsigl adds its own object.
    for name in ("object", "target"):
        spec.delete(spec.body(name))
    spec.delete(spec.geom("floor0"))
    spec.delete(spec.body("floor0"))
    for tex in ("texture:object", "texture:hidden"):
        spec.delete(spec.texture(tex))
    for mat in ("material:object", "material:hidden", "material:target"):
        spec.delete(spec.material(mat))
    for act in list(spec.actuators):
        spec.delete(act)
    for ten in list(spec.tendons):
        spec.delete(ten)
    for sens in list(spec.sensors):
        # Joint-position and touch sensors of the original refer to deleted parts or are unused.
        spec.delete(sens)
    for j in C.WRIST_JOINTS:
        spec.delete(spec.joint(C.PREFIX + j))

    if cfg.fix_thumb_collision_bug:
        for g in spec.geoms:
            if g.name.startswith(C.PREFIX + "V_"):
                g.contype = 0
                g.conaffinity = 0
    _finish_spec(spec, hand, cfg)
    return spec


def _finish_spec(spec: mujoco.MjSpec, hand: HandDescription, cfg: HandConfig) -> None:
    """What every hand gets: its pads' contact dimension, gravity compensation of its finger links, one torque
    motor per joint at the description's limit, and the physics options of ``cfg``."""
    for f in hand.fingers:
        spec.geom(hand.pad_geoms[f]).condim = cfg.tip_condim
    if cfg.finger_gravcomp:
        for f in hand.fingers:
            for b in hand.finger_bodies[f]:
                body = spec.body(b)
                if body is not None:
                    body.gravcomp = 1.0

    for j in hand.joints:
        lim = hand.torque_limits[j]
        act = spec.add_actuator()
        act.name = hand.actuator_name(j)
        act.target = hand.joint_name(j)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = np.array([-lim, lim])
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = np.array([-lim, lim])

    opt = spec.option
    opt.timestep = cfg.timestep
    opt.iterations = cfg.iterations
    opt.gravity = np.array(cfg.gravity, dtype=float)
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cfg.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = cfg.impratio
    opt.noslip_iterations = cfg.noslip_iterations
    opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{cfg.integrator.upper()}")


def build_mjcf_spec(path: str | Path, cfg: HandConfig, hand: HandDescription) -> mujoco.MjSpec:
    """A hand from its own MJCF file, made torque-controlled as the Shadow Hand is: its actuators, tendons and
    sensors deleted, one motor per joint of ``hand`` added at its limit, and ``cfg``'s physics. Every joint,
    tip site, pad and finger body the description names must be in the file (one line names what is not)."""
    path = Path(path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as e:
        raise ValueError(f"hand {hand.name!r}: {path} is not a MuJoCo model: {str(e).splitlines()[0]}") from None
    missing = [hand.joint_name(j) for j in hand.joints if spec.joint(hand.joint_name(j)) is None]
    missing += [s for s in hand.tip_sites.values() if spec.site(s) is None]
    missing += [g for g in hand.pad_geoms.values() if spec.geom(g) is None]
    missing += [b for bs in hand.finger_bodies.values() for b in bs if spec.body(b) is None]
    if missing:
        raise ValueError(f"hand {hand.name!r}: {path.name} has no element named {', '.join(missing)}")
    for el in (*spec.actuators, *spec.tendons, *spec.sensors, *spec.keys):
        spec.delete(el)
    _finish_spec(spec, hand, cfg)
    return spec


#: The physics step the tasks and the skill-1 tests simulate, s, and their noslip iterations: the hand
#: model's own 2 ms and 10, the settings of every shipped run. The grasps are made and cached at the hand
#: model's settings (:class:`HandConfig`); what is simulated on them is set by :func:`set_step_settings`, so
#: the step can be changed without re-making grasps (``--set physics_dt=... --set noslip_iterations=...``).
#: Cheaper settings were measured and not adopted: 2.5 ms without noslip costs half as much per simulated
#: second and 5 ms without noslip 40 %, with fixed-gain FTODG's goal rates within 0.01, but TSIGL trained
#: with more drops under them (docs/findings/training-speed.md).
PHYSICS_DT: float = 0.002
NOSLIP_ITERATIONS: int = 10


def set_step_settings(model: mujoco.MjModel, timestep: float, noslip_iterations: int) -> None:
    """Write the physics step (s) and the noslip post-solver iterations (0: off) into a compiled model."""
    if not (math.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be positive, got {timestep}")
    if not (isinstance(noslip_iterations, int) and noslip_iterations >= 0):
        raise ValueError(f"noslip_iterations must be an integer >= 0, got {noslip_iterations!r}")
    model.opt.timestep = timestep
    model.opt.noslip_iterations = noslip_iterations


#: Name of finger ``f``'s fingertip contact sensor (:func:`add_tip_contact_sensors`).
TIP_CONTACT_SENSOR: str = "tip_contact:{finger}"


def add_tip_contact_sensors(spec: mujoco.MjSpec, hand: HandDescription) -> None:
    """One MuJoCo contact sensor per finger: whether the finger touches the object, and the normal.

    It stands for the tactile fingertips of a real hand: each reports, for the finger's deepest contact
    with the object (any link of the finger, reduce ``mindist``), ``found`` and the contact normal in the
    world frame, pointing from the finger into the object. Only these two fields are asked for, so the
    sensor is evaluated at the position stage and is current after every step of a batch (stage VEL);
    force data would move it to the acceleration stage, one physics step behind. Sensors are outputs
    only: the physics is unchanged. The spec must already hold the object (:func:`tsigl.objects.add_object`).
    """
    found, normal = int(mujoco.mjtConDataField.mjCONDATA_FOUND), int(mujoco.mjtConDataField.mjCONDATA_NORMAL)
    for f in hand.fingers:
        s = spec.add_sensor(name=TIP_CONTACT_SENSOR.format(finger=f), type=mujoco.mjtSensor.mjSENS_CONTACT)
        s.objtype, s.objname = mujoco.mjtObj.mjOBJ_XBODY, hand.finger_bodies[f][0]  # subtree
        s.reftype, s.refname = mujoco.mjtObj.mjOBJ_BODY, C.OBJECT_BODY
        # intprm = (data fields as bits, reduction, slots); reduce 1 is "mindist" as the XML compiler writes it
        s.intprm = [(1 << found) | (1 << normal), 1, 1]
