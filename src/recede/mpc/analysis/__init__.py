"""Analysis of linear MPC designs: the unconstrained law as an LTI system, and a design review.

linear_law, LinearLaw, closed_loop, linear_controller, closed_loop_poles, sensitivity,
complementary_sensitivity, frequency_response, FrequencyResponse
review, Finding, CHECKS
"""

from ._analysis import (FrequencyResponse, LinearLaw, closed_loop, closed_loop_poles, complementary_sensitivity,
                        frequency_response, linear_controller, linear_law, sensitivity)
from ._review import CHECKS, Finding, review

__all__ = ["linear_law", "LinearLaw", "closed_loop", "linear_controller", "closed_loop_poles", "sensitivity",
           "complementary_sensitivity", "frequency_response", "FrequencyResponse", "review", "Finding", "CHECKS"]
