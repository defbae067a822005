"""The VB-CBF safety filter: minimal change of a nominal action under the value's CBF condition."""

from deepra.filter.filter import BatchFilterResult, FilterResult, SafetyFilter
from deepra.filter.qp import CvxpyBoxQP, QPSolution, solve_box_halfspace
from deepra.filter.wrapper import SafetyFilterWrapper

__all__ = [
    "BatchFilterResult",
    "CvxpyBoxQP",
    "FilterResult",
    "QPSolution",
    "SafetyFilter",
    "SafetyFilterWrapper",
    "solve_box_halfspace",
]
