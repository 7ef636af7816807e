name: swap-8
description: 'antipodal swap: 8 agents on a circle of radius 10 m at 5 m, each to
  the opposite point at 2 m/s'
plant: point-mass
controller: {avoidance: separating, perception_radius: 1.0}
environment:
  min: [-15.0, -15.0, 0.0]
  max: [15.0, 15.0, 15.0]
planning: {enabled: true}
vehicles:
- name: agent-00
  mission:
    waypoints:
    - [10.0, 0.0, 5.0]
    - [-10.0, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-01
  mission:
    waypoints:
    - [7.071067812, 7.071067812, 5.0]
    - [-7.071067812, -7.071067812, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-02
  mission:
    waypoints:
    - [0.0, 10.0, 5.0]
    - [0.0, -10.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-03
  mission:
    waypoints:
    - [-7.071067812, 7.071067812, 5.0]
    - [7.071067812, -7.071067812, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-04
  mission:
    waypoints:
    - [-10.0, 0.0, 5.0]
    - [10.0, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-05
  mission:
    waypoints:
    - [-7.071067812, -7.071067812, 5.0]
    - [7.071067812, 7.071067812, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-06
  mission:
    waypoints:
    - [0.0, -10.0, 5.0]
    - [0.0, 10.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-07
  mission:
    waypoints:
    - [7.071067812, -7.071067812, 5.0]
    - [-7.071067812, 7.071067812, 5.0]
    speed: 2.0
    detection_radius: 0.5
fleet: {separation_m: 1.0}
simulation: {max_time: 70.0}
