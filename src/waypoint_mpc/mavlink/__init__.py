"""The simulator as a MAVLink vehicle (``waypoint-mpc serve``) and the controller as an
offboard client (docs/mavlink.md).

- :mod:`.codec`: the MAVLink 2 messages (pymavlink's ``common`` dialect, an optional extra
  imported only here) and the PX4 flight-mode numbers;
- :mod:`.endpoint`: the link (UDP or TCP, as pymavlink writes it), one parser per peer;
- :mod:`.mission_transfer`: the mission protocol's upload and download state machines;
- :mod:`.flight`: the paced closed loop, :func:`waypoint_mpc.simulation.simulate` itself
  run against the wall clock;
- :mod:`.vehicle`: the vehicle (modes, commands, telemetry) that ties them together;
- :mod:`.offboard`: our controller driving any MAVLink vehicle with acceleration setpoints.
"""
