"""Layout -> MJCF: the arm plus one rigid body per key, built with MuJoCo's MjSpec API.

Conditions differ only in the keyboard's contact:
- `mid-air`: key contacts are registered but made extremely soft (stiffness ~0.1 N/m), so the arm
  passes through the keys essentially without force;
- `surface`: keys are rigid and lie on a rigid slab the hand can rest on and push against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from vkbd.layout.geometry import hexagon_outline
from vkbd.layout.schema import Layout
from vkbd.model import constants as C
from vkbd.model.arm import ArmConfig, add_right_arm

Condition = Literal["mid-air", "surface"]
CONDITIONS: tuple[str, ...] = ("mid-air", "surface")

KEY_THICKNESS_M = 0.003  # keys span z in [-thickness, 0] of the keyboard frame: the top face is the plane
SURFACE_THICKNESS_M = 0.02
MIDAIR_SOLREF = (-0.1, -0.01)  # direct stiffness (N/m) and damping (N s/m): no noticeable force
MIDAIR_SOLIMP = (0.0001, 0.0001, 0.001, 0.5, 2.0)


def _quat_from_matrix(R: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(-1))
    return q.tolist()


def _hex_prism_vertices(diameter: float) -> list[float]:
    ring = hexagon_outline(diameter)
    top = np.c_[ring, np.zeros(6)]
    bottom = np.c_[ring, -np.full(6, KEY_THICKNESS_M)]
    return np.concatenate([top, bottom]).reshape(-1).tolist()


def check_condition(condition: str) -> str:
    if condition not in CONDITIONS:
        from vkbd.errors import VkbdError

        raise VkbdError(f"--condition: unknown condition {condition!r}; use one of {', '.join(CONDITIONS)}")
    return condition


def build_spec(layout: Layout, condition: Condition = "mid-air", arm: ArmConfig | None = None) -> mujoco.MjSpec:
    """The whole scene (arm + keyboard) as an MjSpec; `spec.compile()` or `spec.to_xml()` it."""
    check_condition(condition)
    arm = arm or ArmConfig()
    spec = mujoco.MjSpec()
    spec.modelname = f"vkbd-{layout.name}-{condition}"
    add_right_arm(spec, arm)
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480

    R = layout.rotation()
    kb = spec.worldbody.add_body(name=C.KEYBOARD_BODY, pos=list(layout.pose.position_m), quat=_quat_from_matrix(R))
    soft = condition == "mid-air"

    def keyboard_geom(body, **kw):
        g = body.add_geom(contype=0, conaffinity=C.KEYBOARD_CONAFFINITY, group=0, **kw)
        g.priority = 1  # the keyboard's contact parameters win over the arm's
        if soft:
            g.solref = list(MIDAIR_SOLREF)
            g.solimp = list(MIDAIR_SOLIMP)
        else:
            g.solref = [arm.contact_timeconst_s, 1.0]
        return g

    meshes: dict[float, str] = {}
    for key in layout.keys:
        body = kb.add_body(name=C.KEY_BODY_PREFIX + key.label, pos=[key.x, key.y, 0.0])
        rgba = [0.92, 0.92, 0.95, 1.0] if key.label != "space" else [0.85, 0.88, 0.95, 1.0]
        if key.shape == "hexagon":
            d = float(key.size_m)
            if d not in meshes:
                meshes[d] = f"hex_{len(meshes)}"
                spec.add_mesh(name=meshes[d], uservert=_hex_prism_vertices(d))
            g = keyboard_geom(body, name=C.KEY_BODY_PREFIX + key.label, type=mujoco.mjtGeom.mjGEOM_MESH,
                              meshname=meshes[d])
        elif key.shape == "circle":
            g = keyboard_geom(body, name=C.KEY_BODY_PREFIX + key.label, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                              size=[float(key.size_m) / 2, KEY_THICKNESS_M / 2, 0], pos=[0, 0, -KEY_THICKNESS_M / 2])
        else:
            w, h = key.size_m  # type: ignore[misc]
            g = keyboard_geom(body, name=C.KEY_BODY_PREFIX + key.label, type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=[w / 2, h / 2, KEY_THICKNESS_M / 2], pos=[0, 0, -KEY_THICKNESS_M / 2])
        g.rgba = rgba

    if condition == "surface":
        outline = np.concatenate([k.outline() for k in layout.keys])
        lo, hi = outline.min(0) - layout.surface_margin_m, outline.max(0) + layout.surface_margin_m
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        g = keyboard_geom(kb, name=C.SURFACE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[half[0], half[1], SURFACE_THICKNESS_M / 2],
                          pos=[centre[0], centre[1], -KEY_THICKNESS_M - SURFACE_THICKNESS_M / 2])
        g.rgba = [0.45, 0.35, 0.25, 1.0]

    # A camera in front, to the right of and above the keyboard, looking at keyboard and arm (videos).
    target = np.asarray(layout.pose.position_m) * np.array([0.7, 1.0, 0.6])
    eye = np.array([0.75, -0.55, 0.30])
    fwd = target - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    cam_R = np.stack([right, up, -fwd], axis=1)
    spec.worldbody.add_camera(name="overview", pos=eye.tolist(), quat=_quat_from_matrix(cam_R), fovy=50)
    spec.worldbody.add_light(pos=[0.3, -0.3, 1.0], dir=[0, 0.3, -1], diffuse=[0.9, 0.9, 0.9])
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    # The fingertip in the keyboard's frame, computed by MuJoCo in each step's forward pass (with the site
    # positions the step leaves in the data): the press check reads one number per physics step.
    spec.add_sensor(name=C.FINGERTIP_ON_KEYBOARD_SENSOR, type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=C.FINGERTIP_SITE,
                    reftype=mujoco.mjtObj.mjOBJ_XBODY, refname=C.KEYBOARD_BODY)
    return spec


def compile_model(layout: Layout, condition: Condition = "mid-air", arm: ArmConfig | None = None) -> mujoco.MjModel:
    return build_spec(layout, condition, arm).compile()


@dataclass(frozen=True)
class SceneIndex:
    """Named handles into a compiled scene, so the env never looks things up by string on hot paths."""

    joint_qpos: np.ndarray  # qpos address of each arm joint, in JOINTS order
    joint_dof: np.ndarray
    fingertip_site: int
    fingertip_height: int  # index into sensordata: the fingertip centre's height above the keyboard plane
    geom_key: np.ndarray  # geom id -> key index in layout.keys, -1 otherwise
    geom_is_keyboard: np.ndarray  # key or surface geom
    geom_is_arm: np.ndarray
    joint_range: np.ndarray  # (7, 2) radians

    @classmethod
    def of(cls, model: mujoco.MjModel, layout: Layout) -> "SceneIndex":
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.JOINT_NAMES]
        geom_key = np.full(model.ngeom, -1, dtype=np.int64)
        for i, key in enumerate(layout.keys):
            geom_key[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.KEY_BODY_PREFIX + key.label)] = i
        is_kb = geom_key >= 0
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.SURFACE_GEOM)
        if sid >= 0:
            is_kb[sid] = True
        return cls(
            joint_qpos=np.array([model.jnt_qposadr[j] for j in jids]),
            joint_dof=np.array([model.jnt_dofadr[j] for j in jids]),
            fingertip_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, C.FINGERTIP_SITE),
            fingertip_height=int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR,
                                                                    C.FINGERTIP_ON_KEYBOARD_SENSOR)]) + 2,
            geom_key=geom_key,
            geom_is_keyboard=is_kb,
            geom_is_arm=(model.geom_contype & C.ARM_CONTYPE).astype(bool),
            joint_range=np.array([model.jnt_range[j] for j in jids]),
        )
