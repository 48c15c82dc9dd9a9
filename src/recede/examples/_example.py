"""The record every bundled example returns: plant, controllers, initial state and reference."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..sim import SimulationResult, simulate

__all__ = ["Example"]

FloatArray = NDArray[np.float64]


def _empty() -> Mapping[str, Any]:
    return MappingProxyType({})


@dataclass(frozen=True, eq=False, repr=False)
class Example:
    """A closed-loop experiment from the lecture notes, ready to run.

    Attributes
    ----------
    name : str
        Short identifier, for example ``"afti16"``.
    description : str
        One line saying what the experiment shows.
    plant : LinearSystem, NonlinearSystem or PWASystem
        The simulated plant (anything :func:`recede.simulate` takes; here also every controller's model).
    controller : controller
        The main controller (anything :func:`recede.simulate` runs).
    x0 : ndarray, shape (nx,)
        Initial plant state.
    steps : int
        Number of simulated steps.
    r : array_like or callable or None
        Reference, in any form :func:`recede.simulate` takes.
    label : str
        Name of the main controller in comparisons and reports.
    comparisons : mapping of str to controller
        Further controllers run on the same plant, state and reference (may be empty).
    actuator_limits : mapping of str to (lo, hi)
        Actuator saturation per controller name (absent: no saturation).
    preview : bool
        Whether the controllers see future reference samples.
    units : mapping of str to tuple of str
        Units of the plant's channels ``"x"``, ``"u"``, ``"y"`` (for figures).
    w : array_like or callable or None
        Process disturbance, in any form :func:`recede.simulate` takes for ``w`` (None: none).
    """

    name: str
    description: str
    plant: Any
    controller: Any
    x0: FloatArray
    steps: int
    r: Any = None
    label: str = "mpc"
    comparisons: Mapping[str, Any] = field(default_factory=_empty)
    actuator_limits: Mapping[str, tuple[float, float]] = field(default_factory=_empty)
    preview: bool = False
    units: Mapping[str, tuple[str | None, ...]] = field(default_factory=_empty)
    w: Any = None

    @property
    def controllers(self) -> dict[str, Any]:
        """Every controller by name, the main one first."""
        return {self.label: self.controller, **self.comparisons}

    def simulate(self, name: str | None = None) -> SimulationResult:
        """Run one controller (the main one by default) from ``x0`` for ``steps`` steps.

        Parameters
        ----------
        name : str, optional
            A key of :attr:`controllers`.

        Returns
        -------
        SimulationResult
            The closed loop; a fresh copy of the controller is used, so runs are repeatable.

        Raises
        ------
        KeyError
            If ``name`` is not one of the example's controllers.
        """
        key = self.label if name is None else name
        controllers = self.controllers
        if key not in controllers:
            raise KeyError(f"{self.name} has no controller {key!r}; it has {sorted(controllers)}.")
        return simulate(self.plant, controllers[key].replace(), self.x0, self.steps, r=self.r,
                        preview=self.preview, actuator_limits=self.actuator_limits.get(key), w=self.w)

    def run(self) -> SimulationResult | dict[str, SimulationResult]:
        """Run the experiment.

        Returns
        -------
        SimulationResult or dict of str to SimulationResult
            The main controller's closed loop, or, when the example compares controllers, every
            controller's closed loop by name (the main one first).
        """
        if not self.comparisons:
            return self.simulate()
        return {name: self.simulate(name) for name in self.controllers}

    def __repr__(self) -> str:
        extra = f", comparisons={list(self.comparisons)}" if self.comparisons else ""
        return (f"Example({self.name!r}, nx={self.plant.nx}, nu={self.plant.nu}, ny={self.plant.ny}, "
                f"dt={self.plant.dt:g} s, steps={self.steps}, controller={self.label!r}{extra})")


def frozen_vector(values: Any) -> FloatArray:
    """A read-only float64 copy."""
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def frozen_map(mapping: Mapping[str, Any] | None = None) -> Mapping[str, Any]:
    """A read-only view of a dict copy."""
    return MappingProxyType(dict(mapping or {}))
