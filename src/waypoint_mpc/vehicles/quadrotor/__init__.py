"""Full-dynamics quadrotor plant (docs/method.md §9, Table V, docs/quadrotor.md).

Modules, one role each:

- ``params``: vehicle constants and their validation (``QuadrotorParams``, layouts, spins);
- ``dynamics``: rigid body + motors, state layout and quaternion convention, RK4 step;
- ``mixer``: control allocation and its saturation policy;
- ``attitude_control``: geometric SO(3) attitude loop and its gain design;
- ``flight_loop``: the compiled per-period loop (attitude law, mixer, RK4, guards, log);
- ``plant``: ``QuadrotorState`` and ``QuadrotorPlant`` (the ``Plant`` protocol);

Its compiled functions use ``waypoint_mpc.compilation``'s decorators, as all compiled code.
"""

from waypoint_mpc.vehicles.quadrotor.attitude_control import AttitudeController, AttitudeGains
from waypoint_mpc.vehicles.quadrotor.mixer import Mixer, allocation_matrix
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams, RotorLayout
from waypoint_mpc.vehicles.quadrotor.plant import QuadrotorPlant, QuadrotorState

__all__ = [
    "AttitudeController",
    "AttitudeGains",
    "Mixer",
    "QuadrotorParams",
    "QuadrotorPlant",
    "QuadrotorState",
    "RotorLayout",
    "allocation_matrix",
]
