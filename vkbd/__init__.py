"""vkbd: simulate people typing on virtual keyboards with an RL-controlled biomechanical arm.

Pipeline: layout (JSON) -> model (MJCF) -> env -> train -> simulate -> metrics -> score / decode -> tune.
"""

import os as _os
import sys as _sys

__version__ = "0.1.0"


def _headless_gl_default() -> None:
    """Offscreen rendering (videos) on headless Linux: MuJoCo picks its GL backend when first imported, so
    choose EGL here, before any vkbd module imports mujoco, unless the user chose or EGL is missing."""
    if _sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ and "mujoco" not in _sys.modules:
        import ctypes.util

        if ctypes.util.find_library("EGL"):
            _os.environ["MUJOCO_GL"] = "egl"


_headless_gl_default()
