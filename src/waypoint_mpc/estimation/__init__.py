"""State estimation for the user's stack: a Kalman filter on position, velocity and a
disturbance acceleration that fuses IMU samples and delayed GNSS fixes (docs/method.md §13).

It knows nothing of the plants or the simulator: a vehicle's own software can run it beside
the controller (``KalmanEstimator.predict`` each IMU sample, ``update`` each GNSS fix).
"""
