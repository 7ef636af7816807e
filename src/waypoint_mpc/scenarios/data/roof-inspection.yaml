name: roof-inspection
description: >-
  Scenario B of the study: take off, climb 2 m above three 10 m buildings, fly each roof
  0.1 m above it, land. Table B controller, perception radius 1.5 m, wind 0.3 N along y.
plant: quadrotor
vehicle:
  preset: table-v
  mass: 1.0
controller:
  avoidance: face
  horizon: 20
  control_horizon: 20
  period: 0.1
  control_weight: 5.0
  perception_radius: 1.5
  thrust:
    min: [-1.0, -1.0, 2.0]
    max: [1.0, 1.0, 19.81]
mission:
  speed: 4.0
  detection_radius: 0.5
  heading_deg: 0.0
  waypoints:
    - [0, 0, 0]
    - [0, 2, 12]
    - [3, 2, 12]
    - [3, 2, 10.1]
    - [3, 10, 10.1]
    - [3, 10, 12]
    - [8, 10, 12]
    - [8, 10, 10.1]
    - [8, 2, 10.1]
    - [8, 2, 12]
    - [13, 2, 12]
    - [13, 2, 10.1]
    - [13, 10, 10.1]
    - [11, 10, 10.1]
    - [11, 1, 0]
environment:
  min: [-5, -5, -5]
  max: [15, 20, 15]
obstacles:
  - name: building-1
    box: {min: [2, 1, 0], max: [4, 11, 10]}
  - name: building-2
    box: {min: [7, 1, 0], max: [9, 11, 10]}
  - name: building-3
    box: {min: [12, 1, 0], max: [14, 11, 10]}
disturbance:
  force: [0.0, 0.3, 0.0]
simulation:
  max_time: 120
planning:
  enabled: false                 # the study flies its waypoints as given
