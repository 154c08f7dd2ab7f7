"""vkbd: simulate people typing on virtual keyboards with an RL-controlled biomechanical arm.

Pipeline: layout (JSON) -> model (MJCF) -> env -> train -> simulate -> metrics -> score / decode -> tune.
"""

__version__ = "0.1.0"
