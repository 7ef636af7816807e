"""The embeddable controller: reference and switching, prediction model, constraints,
obstacle perception and face choice, the QP, its solver, and the thrust/attitude command.

``guidance`` never imports vehicles, the simulator or the reports: take
:class:`~waypoint_mpc.guidance.controller.GuidanceController` into your own stack and feed
it measured positions and velocities.
"""
