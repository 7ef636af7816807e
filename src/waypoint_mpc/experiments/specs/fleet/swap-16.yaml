name: swap-16
description: 'antipodal swap: 16 agents on a circle of radius 12.7324 m at 5 m, each
  to the opposite point at 2 m/s'
plant: point-mass
controller: {avoidance: separating, perception_radius: 1.0}
environment:
  min: [-17.732395447351628, -17.732395447351628, 0.0]
  max: [17.732395447351628, 17.732395447351628, 15.0]
planning: {enabled: true}
vehicles:
- name: agent-00
  mission:
    waypoints:
    - [12.732395447, 0.0, 5.0]
    - [-12.732395447, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-01
  mission:
    waypoints:
    - [11.763199554, 4.872476792, 5.0]
    - [-11.763199554, -4.872476792, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-02
  mission:
    waypoints:
    - [9.003163162, 9.003163162, 5.0]
    - [-9.003163162, -9.003163162, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-03
  mission:
    waypoints:
    - [4.872476792, 11.763199554, 5.0]
    - [-4.872476792, -11.763199554, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-04
  mission:
    waypoints:
    - [0.0, 12.732395447, 5.0]
    - [0.0, -12.732395447, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-05
  mission:
    waypoints:
    - [-4.872476792, 11.763199554, 5.0]
    - [4.872476792, -11.763199554, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-06
  mission:
    waypoints:
    - [-9.003163162, 9.003163162, 5.0]
    - [9.003163162, -9.003163162, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-07
  mission:
    waypoints:
    - [-11.763199554, 4.872476792, 5.0]
    - [11.763199554, -4.872476792, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-08
  mission:
    waypoints:
    - [-12.732395447, 0.0, 5.0]
    - [12.732395447, 0.0, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-09
  mission:
    waypoints:
    - [-11.763199554, -4.872476792, 5.0]
    - [11.763199554, 4.872476792, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-10
  mission:
    waypoints:
    - [-9.003163162, -9.003163162, 5.0]
    - [9.003163162, 9.003163162, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-11
  mission:
    waypoints:
    - [-4.872476792, -11.763199554, 5.0]
    - [4.872476792, 11.763199554, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-12
  mission:
    waypoints:
    - [0.0, -12.732395447, 5.0]
    - [0.0, 12.732395447, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-13
  mission:
    waypoints:
    - [4.872476792, -11.763199554, 5.0]
    - [-4.872476792, 11.763199554, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-14
  mission:
    waypoints:
    - [9.003163162, -9.003163162, 5.0]
    - [-9.003163162, 9.003163162, 5.0]
    speed: 2.0
    detection_radius: 0.5
- name: agent-15
  mission:
    waypoints:
    - [11.763199554, -4.872476792, 5.0]
    - [-11.763199554, 4.872476792, 5.0]
    speed: 2.0
    detection_radius: 0.5
fleet: {separation_m: 1.0}
simulation: {max_time: 83.7}
