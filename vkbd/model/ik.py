"""Damped least-squares inverse kinematics of the fingertip, within the joint limits.

Used to prove every key is reachable and to find the arm's ready pose above the keyboard.
"""

from __future__ import annotations

import mujoco
import numpy as np

from vkbd.model.compile import SceneIndex


def solve_fingertip(model: mujoco.MjModel, index: SceneIndex, target: np.ndarray, q0: np.ndarray | None = None,
                    iterations: int = 300, damping: float = 0.05, tol: float = 1e-4) -> tuple[np.ndarray, float]:
    """Joint angles (7,) putting the fingertip at `target` (thorax frame) and the remaining error (m)."""
    data = mujoco.MjData(model)
    lo, hi = index.joint_range[:, 0], index.joint_range[:, 1]
    q = np.clip(q0 if q0 is not None else (lo + hi) / 2, lo, hi).astype(float)
    jacp = np.zeros((3, model.nv))
    err = np.inf
    for _ in range(iterations):
        data.qpos[index.joint_qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        e = target - data.site_xpos[index.fingertip_site]
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        mujoco.mj_jacSite(model, data, jacp, None, index.fingertip_site)
        J = jacp[:, index.joint_dof]
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(3), e)
        q = np.clip(q + dq, lo, hi)
    return q, err


# A human-looking start for the solver: arm forward and slightly abducted, elbow bent, thumb up.
READY_SEED_DEG = np.array([70.0, 45.0, -30.0, 80.0, 0.0, 0.0, 0.0])
