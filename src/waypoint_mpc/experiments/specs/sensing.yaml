# Real sensors (docs/method.md §13): random-world missions on both plants, flown on the
# exact state and on the Kalman filter fed px4-defaults sensors at four GNSS delays, with
# and without the disturbance model, in a steady wind (0.3 N, 0.2 N); and, in the two
# `-turbulent` parts, the same steady force with light Dryden turbulence added (the `wind:`
# section: drag on, MIL-F-8785C light at low altitude; the controller is told neither), on
# the exact state and at the goal's 100 ms GNSS delay, with 180 s to fly (drag on the 1 N
# box slows the missions: at 90 s most ran out of time a waypoint short). The study's
# thrust box (Table A, 1 N sideways) is pinned: the figures published from this spec
# (docs/sweeps.md) were flown with it, when it was the default.
name: sensing
description: >-
  Sensors, latency and offset-free MPC on random worlds: both plants, ideal sensors
  (the exact state) or px4-defaults (the Kalman filter) at GNSS delays of 0, 50, 100 and
  200 ms, disturbance model none or estimated, in a steady 0.36 N wind, and the same
  with light turbulence.
worlds: {n_obstacles: [3, 8], size: [40, 40, 20], leg_class: crossing}
set:
  - simulation.max_time=90
  - "disturbance.force=[0.3, 0.2, 0.0]"
  - "controller.thrust={min: [-1.0, -1.0, 2.0], max: [1.0, 1.0, 19.81]}"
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
  - name: ideal-turbulent
    description: ideal sensors, the exact state, light turbulence beside the steady force
    set: [wind.turbulence.intensity=light, simulation.max_time=180]
    grid:
      plant: [point-mass, quadrotor]
      controller.disturbance_model: [none, estimated]
  - name: px4-turbulent
    description: px4-defaults sensors, the Kalman filter, light turbulence beside the steady force
    set:
      - sensors.preset=px4-defaults
      - controller.estimator=kalman
      - wind.turbulence.intensity=light
      - simulation.max_time=180
    run_name: "{part}-{plant}-d{sensors.gnss.delay_s:g}-{controller.disturbance_model}-r{repeat}"
    grid:
      plant: [point-mass, quadrotor]
      sensors.gnss.delay_s: [0.1]
      controller.disturbance_model: [none, estimated]
