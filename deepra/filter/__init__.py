"""The VB-CBF safety filter: minimal change of a nominal action under the value's CBF condition."""

from deepra.filter.filter import FilterResult, SafetyFilter
from deepra.filter.qp import CvxpyBoxQP, QPSolution, solve_box_halfspace

__all__ = ["CvxpyBoxQP", "FilterResult", "QPSolution", "SafetyFilter", "solve_box_halfspace"]
