"""Joint table of the arm (Table 1 of Hetzel et al. 2021, after Fischer et al. 2021).

Order matters: it is the order of the joints in qpos, of the actuators in ctrl and of the
observation's joint entries.
"""

from __future__ import annotations

from typing import NamedTuple


class JointSpec(NamedTuple):
    name: str
    lower_deg: float
    upper_deg: float
    peak_torque_nm: float


JOINTS: tuple[JointSpec, ...] = (
    JointSpec("elevation_plane", -90.0, 130.0, 36.01),
    JointSpec("shoulder_elevation", 0.0, 180.0, 60.97),
    JointSpec("shoulder_rotation", -90.0, 20.0, 19.37),
    JointSpec("elbow_flexion", 0.0, 130.0, 12.57),
    JointSpec("forearm_rotation", -90.0, 90.0, 1.03),
    JointSpec("wrist_deviation", -10.0, 25.0, 2.14),
    JointSpec("wrist_flexion", -70.0, 70.0, 1.53),
)

JOINT_NAMES = tuple(j.name for j in JOINTS)
PEAK_TORQUES = tuple(j.peak_torque_nm for j in JOINTS)
N_JOINTS = len(JOINTS)

FINGERTIP_RADIUS_M = 0.005  # 10 mm diameter sphere at the index fingertip (Sect. 3.1)

# Collision bits: arm geoms (contype=ARM) touch keyboard geoms (conaffinity=KEYBOARD) and nothing else.
ARM_CONTYPE = 1
KEYBOARD_CONAFFINITY = 1

FINGERTIP_SITE = "fingertip"
KEY_BODY_PREFIX = "key_"
KEYBOARD_BODY = "keyboard"
FINGERTIP_ON_KEYBOARD_SENSOR = "fingertip_on_keyboard"  # the fingertip site in the keyboard's frame (z: height)
SURFACE_GEOM = "surface"
