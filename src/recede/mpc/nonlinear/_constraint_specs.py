"""The protocol's view of resolved constraints (what NonlinearMPC and HybridMPC impose), as ConstraintSpecs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec
from .._constraints import ResolvedConstraints

FloatArray = NDArray[np.float64]

__all__ = ["resolved_specs", "frozen_copy"]


def resolved_specs(resolved: ResolvedConstraints) -> tuple[ConstraintSpec, ...]:
    """Bounds with a finite side and polytopes per signal ("soft" where softened, else "hard"), and the terminal
    set as ``"x_N"``."""
    specs = []
    for signal, (lo, hi) in resolved.bounds.items():
        if np.isfinite(lo).any() or np.isfinite(hi).any():
            specs.append(ConstraintSpec(signal, "soft" if signal in resolved.soft else "hard", frozen_copy(lo),
                                        frozen_copy(hi)))
    for signal, poly in resolved.polytopes.items():
        specs.append(ConstraintSpec(signal, "soft" if signal in resolved.soft else "hard", set=poly))
    if resolved.terminal_set is not None:
        specs.append(ConstraintSpec("x_N", "hard", set=resolved.terminal_set))
    return tuple(specs)


def frozen_copy(value: FloatArray) -> FloatArray:
    """A read-only copy (a spec must not give write access to the controller's data)."""
    copy = np.array(value, dtype=np.float64)
    copy.flags.writeable = False
    return copy
