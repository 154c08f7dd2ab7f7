"""Design sweeps (`vkbd sweep`): key size, keyboard distance and tilt, simulated per variant on dask.

The paper's promise (Sect. 1, 4.2, 5.2) is that the model can evaluate design parameters that are too
expensive to test with users; this package turns a grid of such parameters into layout variants,
simulates each on a dask.distributed cluster and reports metrics with 95 % CIs and a recommendation.
"""

from vkbd.sweep.grid import PARAMS, GridPoint, ParamSpec, grid_points, parse_param, parse_params

__all__ = ["PARAMS", "GridPoint", "ParamSpec", "grid_points", "parse_param", "parse_params"]
