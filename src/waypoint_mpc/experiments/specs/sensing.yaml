# Real sensors (docs/method.md §13): random-world missions on both plants, flown on the
# exact state and on the Kalman filter fed px4-defaults sensors at four GNSS delays, with
# and without the disturbance model, in a steady wind (0.3 N, 0.2 N). A turbulent-wind axis
# needs the `wind:` section (not part of this spec's branch); see docs/sweeps.md.
name: sensing
description: >-
  Sensors, latency and offset-free MPC on random worlds: both plants, ideal sensors
  (the exact state) or px4-defaults (the Kalman filter) at GNSS delays of 0, 50, 100 and
  200 ms, disturbance model none or estimated, in a steady 0.36 N wind.
worlds: {n_obstacles: [3, 8], size: [40, 40, 20], leg_class: crossing}
set: [simulation.max_time=90, "disturbance.force=[0.3, 0.2, 0.0]"]
repeats: 10
run_name: "{part}-{plant}-{controller.disturbance_model}-r{repeat}"
parts:
  - name: ideal
    description: ideal sensors, the exact state
    grid:
      plant: [point-mass, quadrotor]
      controller.disturbance_model: [none, estimated]
  - name: px4
    description: px4-defaults sensors, the Kalman filter
    set: [sensors.preset=px4-defaults, controller.estimator=kalman]
    run_name: "{part}-{plant}-d{sensors.gnss.delay_s:g}-{controller.disturbance_model}-r{repeat}"
    grid:
      plant: [point-mass, quadrotor]
      sensors.gnss.delay_s: [0.0, 0.05, 0.1, 0.2]
      controller.disturbance_model: [none, estimated]
