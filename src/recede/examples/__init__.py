"""The plants and controllers of the lecture notes, as ready-to-run experiments.

Each function returns an :class:`Example` (plant, controller(s), initial state, reference);
``example.run()`` simulates it. TOML specs of the same experiments, for ``recede run``, ship in
``recede/examples/specs/`` (``recede examples`` lists them).

Example                  frozen record of one experiment; ``.run()``, ``.simulate(name)``
double_integrator        1/s^2 at 1 s, N = 2, |u| <= 1 (variants "notes", "state_constraint", "lqr")
tracking                 G(s) = 1/(s^2 + 0.4 s + 1) unit step (variants "unconstrained", "amplitude",
                         "slew")
afti16                   AFTI-16 pitch step; constrained MPC vs saturated unconstrained MPC
                         (variants "constrained", "wy100", "attack_limit", "saturated")
dc_servo                 DC servomotor with a flexible shaft and a torque limit ("step", "sine")
pid_matching             controller matching: an MPC equal to a PID until |u| <= 24 binds; saturated
                         PID vs constrained MPC (``PIDMatching``, ``pid_gain``, ``pid_matching_plant``)
double_integrator_plant, tracking_plant, afti16_plant, dc_servo_plant
                         the plants alone
quadcopter               the notes' planar quadcopter: velocities and pitch to zero by NonlinearMPC
                         (modes "sqp", "rti", "ltv"); ``quadcopter_system`` the NonlinearSystem alone
planar_drone             the notes' planar drone on a windy day: adaptive robust MPC, adaptive tightening MPC and
                         tube MPC under unknown wind drag (``PlanarDrone``, ``planar_drone_plant``,
                         ``DragFeatures``); ``windy_planar_drone`` the same as an Example
bioreactor               the fed-batch bioreactor with DC-TMPC and set-membership estimation
                         (``BioreactorExample``, ``BioreactorPlant``); ``bioreactor_comparison`` as an Example
quadcopter_dc            the quadcopter's velocity/pitch dynamics under DC-TMPC on a DC polynomial model
chance_constrained       a speed limit held with probability 0.9 on a noisy double integrator: StochasticMPC,
                         ScenarioMPC and a nominal LinearMPC (``chance_constrained_controllers``)
pwa_rotation             the PWA system of Bemporad & Morari (1999) under HybridMPC (MIQP, our branch-and-bound,
                         MILP); ``pwa_rotation_plant`` the PWASystem alone
EXAMPLES                 name -> example function
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

from ._afti16 import afti16, afti16_plant
from ._bioreactor import BioreactorExample, BioreactorPlant, bioreactor, bioreactor_comparison
from ._chance_constrained import chance_constrained, chance_constrained_controllers
from ._dc_quadcopter import quadcopter_dc
from ._dc_servo import dc_servo, dc_servo_plant
from ._double_integrator import double_integrator, double_integrator_plant
from ._example import Example
from ._pid_matching import PIDMatching, pid_gain, pid_matching, pid_matching_plant
from ._planar_drone import DragFeatures, PlanarDrone, planar_drone, planar_drone_plant, windy_planar_drone
from ._pwa_rotation import pwa_rotation, pwa_rotation_plant
from ._quadcopter import quadcopter, quadcopter_system
from ._tracking import tracking, tracking_plant

__all__ = [
    "Example", "EXAMPLES",
    "double_integrator", "tracking", "afti16", "dc_servo",
    "double_integrator_plant", "tracking_plant", "afti16_plant", "dc_servo_plant",
    "pid_matching", "pid_matching_plant", "pid_gain", "PIDMatching",
    "quadcopter", "quadcopter_system",
    "planar_drone", "planar_drone_plant", "PlanarDrone", "DragFeatures", "windy_planar_drone",
    "bioreactor", "bioreactor_comparison", "BioreactorExample", "BioreactorPlant", "quadcopter_dc",
    "pwa_rotation", "pwa_rotation_plant", "chance_constrained", "chance_constrained_controllers",
]

EXAMPLES: Mapping[str, Callable[..., Example]] = MappingProxyType({
    "double_integrator": double_integrator,
    "tracking": tracking,
    "afti16": afti16,
    "dc_servo": dc_servo,
    "quadcopter": quadcopter,
    "planar_drone": windy_planar_drone,
    "bioreactor": bioreactor_comparison,
    "pwa_rotation": pwa_rotation,
    "chance_constrained": chance_constrained,
})
