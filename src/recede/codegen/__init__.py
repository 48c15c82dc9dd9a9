"""Library-free C99 for condensed linear, offset-free, explicit, tube and tightening MPC, and a ctypes harness.

generate_c   write the C for a controller: ``<prefix>.h``, ``<prefix>_data.h``, ``<prefix>_data.c`` (the
             problem data) and the fixed logic files: ``<prefix>_qp.c`` (dual active-set QP solver) for a
             condensed LinearMPC, plus ``<prefix>_observer.c`` (steady-state Kalman filter) for an
             OffsetFreeMPC, or ``<prefix>_explicit.c`` (search tree and region table) for an ExplicitMPC; a
             controller whose step is one QP in theta = x with a move map (TubeMPC, ConstraintTighteningMPC,
             RobustMPC, DisturbanceFeedbackMPC: proximal-point iterations for its semidefinite Hessian) gets the
             map ``u = S z + T x + c`` in ``<prefix>_qp.c``, and an OutputFeedbackTubeMPC
             also ``<prefix>_observer.c`` (its Luenberger observer), a StochasticMPC ``<prefix>_observer.c`` with its
             nominal state and error age
compile      generate, build with the system C compiler and load: a drop-in controller
CompiledMPC  the compiled LinearMPC / OffsetFreeMPC: ``solve``, ``__call__``, ``nx, nu, ny, horizon, bounds``
CompiledExplicitMPC  the compiled ExplicitMPC, likewise
CompiledRobustMPC  the compiled TubeMPC / ConstraintTighteningMPC / RobustMPC / OutputFeedbackTubeMPC /
                   DisturbanceFeedbackMPC / StochasticMPC, likewise

Codegen only reads frozen controllers; see docs/codegen.md.
"""

from ._compile import CFLAGS, CompiledMPC, build_library, compile, find_compiler
from ._compile_explicit import CompiledExplicitMPC
from ._compile_robust import CompiledRobustMPC
from ._generate import generate_c

__all__ = ["generate_c", "compile", "CompiledMPC", "CompiledExplicitMPC", "CompiledRobustMPC", "CFLAGS",
           "build_library", "find_compiler"]
