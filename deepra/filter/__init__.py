"""The VB-CBF safety filter: minimal change of a nominal action under the value's CBF condition."""

from deepra.filter.filter import BatchFilterResult, FilterResult, SafetyFilter, filter_from_config
from deepra.filter.qp import CvxpyBoxQP, QPSolution, solve_box_halfspace
from deepra.filter.settings import FILTER_KEYS, FilterSettings
from deepra.filter.wrapper import SafetyFilterWrapper

__all__ = [
    "FILTER_KEYS",
    "BatchFilterResult",
    "CvxpyBoxQP",
    "FilterResult",
    "FilterSettings",
    "QPSolution",
    "SafetyFilter",
    "SafetyFilterWrapper",
    "filter_from_config",
    "solve_box_halfspace",
]
