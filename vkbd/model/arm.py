"""Our 7-DOF right arm, written from anthropometric tables (see docs/arm-model.md).

Frame (the "thorax frame", fixed to the world): origin at the manubrium (incisura jugularis),
x forward (anterior), y to the user's left, z up. Units: metres, kilograms, radians.

The arm hangs down at q = 0. Joint axes (each expressed after the preceding rotations):
elevation plane about z (0 = frontal/abduction plane, +90 deg = forward flexion plane);
shoulder elevation about the rotated -x; shoulder rotation about the humerus (+ = external);
elbow flexion about -y (+ = forearm forward); forearm rotation about the forearm (+ = supination,
0 = thumb forward when hanging); wrist deviation about +y (+ = ulnar); wrist flexion about +x
(+ = towards the palm, which faces medially at q = 0).
"""

from __future__ import annotations

import math

import mujoco
from pydantic import BaseModel, ConfigDict, Field

from vkbd.model import constants as C


class SegmentFractions(BaseModel):
    """de Leva (1996) adjusted Zatsiorsky-Seluyanov parameters, male, as fractions."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    mass: float  # of body mass
    com: float  # of segment length, from the proximal joint
    gyration: tuple[float, float, float]  # radii of gyration (sagittal, transverse, longitudinal) / length


from vkbd.model.actuator import MotorModel

# The surface contact's time constant (MuJoCo's default solref) before the arm recorded one.
LEGACY_CONTACT_TIMECONST_S = 0.02
# Joint damping before policies recorded their arm (metadata "arm"): what a policy without it was trained with.
LEGACY_DAMPING: tuple[float, ...] = (1.0, 1.0, 0.5, 0.5, 0.05, 0.05, 0.05)
# The paper's instantaneous torque motors: what a policy that recorded no motor was trained with.
INSTANT = MotorModel(actuator="instant")


class ArmConfig(BaseModel):
    """Anthropometry, passive joint dynamics and actuator of the arm (sources: docs/arm-model.md)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    body_mass_kg: float = Field(73.0, gt=0)  # de Leva (1996) male reference subject
    upper_arm_length_m: float = Field(0.2817, gt=0)  # shoulder joint centre -> elbow joint centre
    forearm_length_m: float = Field(0.2689, gt=0)  # elbow joint centre -> wrist joint centre
    hand_length_m: float = Field(0.0862, gt=0)  # wrist joint centre -> 3rd metacarpale (de Leva)
    pointing_reach_m: float = Field(0.175, gt=0)  # wrist -> index fingertip centre, pointing pose
    index_offset_m: float = 0.018  # fingertip off the forearm axis towards the thumb (radial) side
    shoulder_offset_m: tuple[float, float, float] = (-0.03, -0.18, -0.02)  # right GH centre vs manubrium
    upper_arm_radius_m: float = 0.045
    forearm_radius_m: float = 0.032
    hand_radius_m: float = 0.022
    finger_radius_m: float = 0.009
    upper_arm: SegmentFractions = SegmentFractions(mass=0.0271, com=0.5772, gyration=(0.285, 0.269, 0.158))
    forearm: SegmentFractions = SegmentFractions(mass=0.0162, com=0.4574, gyration=(0.276, 0.265, 0.121))
    hand: SegmentFractions = SegmentFractions(mass=0.0061, com=0.7900, gyration=(0.628, 0.513, 0.401))
    # Passive joints: armature within the range of the MoBL-ARMS MuJoCo conversions (rotor inertia that also
    # keeps the light distal segments stable), damping 0.5 N·m·s/rad as in User-in-the-Box's MoBL-ARMS model.
    armature: tuple[float, ...] = (0.1, 0.1, 0.05, 0.05, 0.01, 0.01, 0.01)
    damping: tuple[float, ...] = (0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5)
    motor: MotorModel = MotorModel()
    timestep_s: float = Field(0.002, gt=0)
    # Surface condition: time constant of the contact between the arm and the rigid keys and slab (MuJoCo
    # solref, critically damped). 2 timesteps, MuJoCo's stiffest stable value: a 1 m/s tap sinks 1.8 mm,
    # within the fingertip pulp's few millimetres of give; MuJoCo's default 0.02 s let it sink 5 mm.
    contact_timeconst_s: float = Field(0.004, gt=0)

    @property
    def max_reach_m(self) -> float:
        """Straight-arm distance shoulder -> fingertip; a key farther than this is out of reach."""
        return self.upper_arm_length_m + self.forearm_length_m + self.pointing_reach_m


def _segment_inertial(body: mujoco.MjsBody, mass: float, length: float, frac: SegmentFractions) -> None:
    """Mass at the CoM on the segment's long axis (-z), diagonal inertia from radii of gyration."""
    r_sag, r_tra, r_lon = (g * length for g in frac.gyration)
    body.mass = mass
    body.ipos = [0.0, 0.0, -frac.com * length]
    # local x: anterior (sagittal axis rotation), y: lateral (transverse), z: longitudinal
    body.inertia = [mass * r_tra**2, mass * r_sag**2, mass * r_lon**2]
    body.explicitinertial = True


def _hinge(body: mujoco.MjsBody, index: int, axis: tuple[float, float, float], cfg: ArmConfig) -> None:
    spec = C.JOINTS[index]
    body.add_joint(
        name=spec.name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=list(axis),
        range=[math.radians(spec.lower_deg), math.radians(spec.upper_deg)],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=cfg.armature[index],
        damping=cfg.damping[index],
    )


def _arm_geom(body: mujoco.MjsBody, name: str, **kw) -> mujoco.MjsGeom:
    g = body.add_geom(name=name, contype=C.ARM_CONTYPE, conaffinity=0, group=1, **kw)
    g.rgba = [0.85, 0.7, 0.6, 1.0]
    return g


def add_right_arm(spec: mujoco.MjSpec, cfg: ArmConfig | None = None) -> None:
    """Add thorax, 7 hinge joints, their torque motors and the fingertip site to `spec`.

    The motors' dynamics (`cfg.motor`) are integrated by the env, which writes the activation into ctrl."""
    cfg = cfg or ArmConfig()
    spec.option.timestep = cfg.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.degree = False

    thorax = spec.worldbody.add_body(name="thorax")
    t = thorax.add_geom(name="thorax", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.12, 0.18, 0],
                        pos=[-0.10, 0, -0.20], contype=0, conaffinity=0, group=2)
    t.rgba = [0.6, 0.6, 0.65, 0.4]
    thorax.add_site(name="manubrium", pos=[0, 0, 0], size=[0.008, 0, 0], rgba=[1, 0, 0, 1])

    m = cfg.body_mass_kg
    upper = thorax.add_body(name="upper_arm", pos=list(cfg.shoulder_offset_m))
    _segment_inertial(upper, cfg.upper_arm.mass * m, cfg.upper_arm_length_m, cfg.upper_arm)
    _hinge(upper, 0, (0, 0, 1), cfg)
    _hinge(upper, 1, (-1, 0, 0), cfg)
    _hinge(upper, 2, (0, 0, -1), cfg)
    _arm_geom(upper, "upper_arm", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[cfg.upper_arm_radius_m, 0, 0],
              fromto=[0, 0, -cfg.upper_arm_radius_m, 0, 0, -cfg.upper_arm_length_m + 0.02])

    fore = upper.add_body(name="forearm", pos=[0, 0, -cfg.upper_arm_length_m])
    _segment_inertial(fore, cfg.forearm.mass * m, cfg.forearm_length_m, cfg.forearm)
    _hinge(fore, 3, (0, -1, 0), cfg)
    _hinge(fore, 4, (0, 0, -1), cfg)
    _arm_geom(fore, "forearm", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[cfg.forearm_radius_m, 0, 0],
              fromto=[0, 0, -0.03, 0, 0, -cfg.forearm_length_m + 0.01])

    hand = fore.add_body(name="hand", pos=[0, 0, -cfg.forearm_length_m])
    _segment_inertial(hand, cfg.hand.mass * m, cfg.hand_length_m, cfg.hand)
    _hinge(hand, 5, (0, 1, 0), cfg)
    _hinge(hand, 6, (1, 0, 0), cfg)
    palm_end = 0.55 * cfg.pointing_reach_m
    _arm_geom(hand, "palm", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[cfg.hand_radius_m, 0, 0],
              fromto=[0, 0, -0.02, cfg.index_offset_m * 0.5, 0, -palm_end + cfg.hand_radius_m])
    tip = [cfg.index_offset_m, 0, -cfg.pointing_reach_m]
    _arm_geom(hand, "index_finger", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[cfg.finger_radius_m, 0, 0],
              fromto=[cfg.index_offset_m, 0, -palm_end, tip[0], 0, tip[2] + cfg.finger_radius_m + C.FINGERTIP_RADIUS_M])
    ft = _arm_geom(hand, "fingertip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[C.FINGERTIP_RADIUS_M, 0, 0], pos=tip)
    ft.rgba = [0.9, 0.2, 0.2, 1.0]
    hand.add_site(name=C.FINGERTIP_SITE, pos=tip, size=[0.002, 0, 0])

    for j in C.JOINTS:
        spec.add_actuator(
            name=j.name,
            target=j.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[j.peak_torque_nm, 0, 0, 0, 0, 0],
            ctrlrange=[-1.0, 1.0],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )  # ctrl is the activation (vkbd.model.actuator): torque = ctrl * peak torque
