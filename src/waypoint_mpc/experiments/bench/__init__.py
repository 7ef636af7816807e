"""The benchmarks behind ``waypoint-mpc bench`` (figures, never assertions): ``suite`` runs
them all (the point-mass and quadrotor steps itself); ``avoidance``, ``planning``, ``city``
and ``sweep`` time their parts; ``quadrotor_rtf`` gives the real-time factors of the
quadrotor plant and of RotorPy."""
