name: thesis-a2
description: >-
  Scenario family A, sequence A2 ("top face"): one 10 m box, the vehicle descends onto its
  top face and flies over it. Table A controller; v = 3 m/s and perception radius 1.0 m by default (the study
  also flew v = 4, 5 and radii 0, 0.1, 0.5). Wind 0.1 N along x.
plant: quadrotor
vehicle:
  preset: table-v
  mass: 1.0
controller:
  avoidance: face
  horizon: 20
  control_horizon: 20
  period: 0.1
  control_weight: 20.0
  perception_radius: 1.0
  thrust:
    min: [-1.0, -1.0, 2.0]
    max: [1.0, 1.0, 19.81]
mission:
  speed: 3.0
  detection_radius: 1.0
  heading_deg: 0.0
  waypoints:
    - [9, 8, 16]
    - [12, 11, 16]
    - [12, 11, 10.5]
    - [20, 11, 10.5]
environment:
  min: [-5, -5, -5]
  max: [50, 50, 50]
obstacles:
  - name: box
    box: {min: [6, 6, 0], max: [16, 16, 10]}
disturbance:
  force: [0.1, 0.0, 0.0]
simulation:
  max_time: 60
planning:
  enabled: false                 # the study flies its waypoints as given
