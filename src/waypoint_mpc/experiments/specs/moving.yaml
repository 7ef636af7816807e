# Moving obstacles on random-world missions (docs/moving.md §6, issue 21's goal: 10 moving
# obstacles at up to half the vehicle's speed, at least 99% of missions clean where an
# escape exists). Every world gets 10 boxes (1.2 to 3.6 m sides) patrolling across or
# orbiting through its legs at 0.375 to 1.5 m/s (half the 3 m/s reference speed at most),
# predicted at constant velocity from their current pose and velocity. Both plants; the
# default controller (the tilt pyramid, 35 deg: 4.9 N sideways at hover), the same with the
# study's Table A box (1 N sideways) and with a box of 5 N sideways (up to about 36 deg of
# tilt at hover), which separate the guidance from the lateral authority. Paired seeds:
# repeat r flies the same world and the same moving obstacles in every cell. `repeats`
# sizes it (100: 600 runs).
name: moving
description: >-
  Random-world missions with 10 moving obstacles at up to half the reference speed:
  clean missions, collisions with moving obstacles (and how many could not be escaped)
  and minimum clearance, on both plants, with the default thrust limit (the tilt pyramid),
  the study's Table A box and a box of 5 N sideways.
worlds: {leg_class: crossing, n_moving: 10, moving_speed: 1.5}
grid:
  plant: [point-mass, quadrotor]
repeats: 100
parts:
  - name: default
    description: the default controller (the tilt pyramid, 35 deg, 2 to 19.81 N)
  - name: table-a
    description: the study's Table A box (1 N sideways)
    set:
      - "controller.thrust={min: [-1.0, -1.0, 2.0], max: [1.0, 1.0, 19.81]}"
  - name: box-5n
    description: a thrust box of 5 N sideways
    set:
      - "controller.thrust={min: [-5.0, -5.0, 2.0], max: [5.0, 5.0, 19.81]}"
