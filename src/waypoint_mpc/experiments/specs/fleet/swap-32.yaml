name: swap-32
description: 'antipodal swap: 32 agents on a circle of radius 25.4648 m at 5 m, each
  to the opposite point at 2 m/s'
plant: point-mass
controller: {avoidance: separating, perception_radius: 1.0}
environment:
  min: [-30.464790894703256, -30.464790894703256, 0.0]
  max: [30.464790894703256, 30.464790894703256, 15.0]
planning: {enabled: true}
vehicles:
- name: agent-00
  mission:
    waypoints:
    - [25.464790895, 0.0, 5.0]
    - [-25.464790895, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-01
  mission:
    waypoints:
    - [24.975492078, 4.967934256, 5.0]
    - [-24.975492078, -4.967934256, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-02
  mission:
    waypoints:
    - [23.526399107, 9.744953584, 5.0]
    - [-23.526399107, -9.744953584, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-03
  mission:
    waypoints:
    - [21.173199813, 14.147479811, 5.0]
    - [-21.173199813, -14.147479811, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-04
  mission:
    waypoints:
    - [18.006326323, 18.006326323, 5.0]
    - [-18.006326323, -18.006326323, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-05
  mission:
    waypoints:
    - [14.147479811, 21.173199813, 5.0]
    - [-14.147479811, -21.173199813, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-06
  mission:
    waypoints:
    - [9.744953584, 23.526399107, 5.0]
    - [-9.744953584, -23.526399107, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-07
  mission:
    waypoints:
    - [4.967934256, 24.975492078, 5.0]
    - [-4.967934256, -24.975492078, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-08
  mission:
    waypoints:
    - [0.0, 25.464790895, 5.0]
    - [0.0, -25.464790895, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-09
  mission:
    waypoints:
    - [-4.967934256, 24.975492078, 5.0]
    - [4.967934256, -24.975492078, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-10
  mission:
    waypoints:
    - [-9.744953584, 23.526399107, 5.0]
    - [9.744953584, -23.526399107, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-11
  mission:
    waypoints:
    - [-14.147479811, 21.173199813, 5.0]
    - [14.147479811, -21.173199813, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-12
  mission:
    waypoints:
    - [-18.006326323, 18.006326323, 5.0]
    - [18.006326323, -18.006326323, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-13
  mission:
    waypoints:
    - [-21.173199813, 14.147479811, 5.0]
    - [21.173199813, -14.147479811, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-14
  mission:
    waypoints:
    - [-23.526399107, 9.744953584, 5.0]
    - [23.526399107, -9.744953584, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-15
  mission:
    waypoints:
    - [-24.975492078, 4.967934256, 5.0]
    - [24.975492078, -4.967934256, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-16
  mission:
    waypoints:
    - [-25.464790895, 0.0, 5.0]
    - [25.464790895, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-17
  mission:
    waypoints:
    - [-24.975492078, -4.967934256, 5.0]
    - [24.975492078, 4.967934256, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-18
  mission:
    waypoints:
    - [-23.526399107, -9.744953584, 5.0]
    - [23.526399107, 9.744953584, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-19
  mission:
    waypoints:
    - [-21.173199813, -14.147479811, 5.0]
    - [21.173199813, 14.147479811, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-20
  mission:
    waypoints:
    - [-18.006326323, -18.006326323, 5.0]
    - [18.006326323, 18.006326323, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-21
  mission:
    waypoints:
    - [-14.147479811, -21.173199813, 5.0]
    - [14.147479811, 21.173199813, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-22
  mission:
    waypoints:
    - [-9.744953584, -23.526399107, 5.0]
    - [9.744953584, 23.526399107, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-23
  mission:
    waypoints:
    - [-4.967934256, -24.975492078, 5.0]
    - [4.967934256, 24.975492078, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-24
  mission:
    waypoints:
    - [0.0, -25.464790895, 5.0]
    - [0.0, 25.464790895, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-25
  mission:
    waypoints:
    - [4.967934256, -24.975492078, 5.0]
    - [-4.967934256, 24.975492078, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-26
  mission:
    waypoints:
    - [9.744953584, -23.526399107, 5.0]
    - [-9.744953584, 23.526399107, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-27
  mission:
    waypoints:
    - [14.147479811, -21.173199813, 5.0]
    - [-14.147479811, 21.173199813, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-28
  mission:
    waypoints:
    - [18.006326323, -18.006326323, 5.0]
    - [-18.006326323, 18.006326323, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-29
  mission:
    waypoints:
    - [21.173199813, -14.147479811, 5.0]
    - [-21.173199813, 14.147479811, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-30
  mission:
    waypoints:
    - [23.526399107, -9.744953584, 5.0]
    - [-23.526399107, 9.744953584, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-31
  mission:
    waypoints:
    - [24.975492078, -4.967934256, 5.0]
    - [-24.975492078, 4.967934256, 5.0]
    speed: 2.0
    detection_radius: 0.5
fleet: {separation_m: 1.0}
simulation: {max_time: 147.3}
