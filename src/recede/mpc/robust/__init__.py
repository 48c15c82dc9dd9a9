"""Robust and adaptive MPC for x+ = A x + B u + w, w in a bounded set W.

TubeMPC, RobustMPC, ConstraintTighteningMPC, DisturbanceFeedbackMPC, OutputFeedbackTubeMPC
                       tube, open-loop tightening, closed-loop tightening, disturbance feedback, output feedback
AdaptiveTighteningMPC  a learned model in the cost over a robust tightening
AdaptiveRobustMPC      matched-uncertainty cancellation with a shrinking disturbance set
RobustCertificate, Check   what ``certificate()`` checked, by LPs
"""

from ._adaptive_tightening import AdaptiveTighteningMPC
from .._robust_design import Check, RobustCertificate
from ._disturbance_feedback import DisturbanceFeedbackMPC
from ._output_feedback import OutputFeedbackTubeMPC
from ._tightening import ConstraintTighteningMPC, RobustMPC
from ._tube import TubeMPC
from ._uncertainty_cancellation import AdaptiveRobustMPC

__all__ = ["TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC",
           "AdaptiveTighteningMPC", "AdaptiveRobustMPC", "RobustCertificate", "Check"]
