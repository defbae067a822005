"""Grid Hamilton-Jacobi reachability: grids, upwind schemes, the solver and ``GridValue``."""

from deepra.grid.grid import Axis, Grid
from deepra.grid.solver import SolverSettings, solve
from deepra.grid.value import GridValue

__all__ = ["Axis", "Grid", "GridValue", "SolverSettings", "solve"]
