name: city-inspection
description: >-
  A 120 m square city block of 25 buildings (12-36 m tall, two rotated towers) on a
  street grid. The mission starts over a pad at a street corner, inspects five roofs
  3 m above their centres and lands across town; five of its six legs run straight through buildings,
  so the route planner inserts via-points and the separating constraints keep the clearance.
plant: quadrotor
controller:
  avoidance: separating
  perception_radius: 2.0
mission:
  speed: 3.0
  detection_radius: 1.0
  waypoints:
    - [4, 4, 1]    # 1 m over the take-off pad
    - [37, 59, 35]    # 3 m above block-12
    - [81, 81, 15]    # 3 m above block-33
    - [59, 103, 21]    # 3 m above block-24
    - [103, 15, 23]    # 3 m above block-40
    - [15, 59, 15]    # 3 m above block-02
    - [116, 116, 1]    # 1 m over the landing pad
environment: {min: [0, 0, 0], max: [120, 120, 45]}
obstacles:
  - {name: block-00, box: {min: [8, 8, 0], max: [22, 22, 18]}}
  - {name: block-01, box: {min: [8, 30, 0], max: [22, 44, 30]}}
  - {name: block-02, box: {min: [8, 52, 0], max: [22, 66, 12]}}
  - {name: block-03, box: {min: [8, 74, 0], max: [22, 88, 24]}}
  - {name: block-04, box: {min: [8, 96, 0], max: [22, 110, 36]}}
  - {name: block-10, box: {min: [30, 8, 0], max: [44, 22, 24]}}
  - {name: block-11, box: {min: [30, 30, 0], max: [44, 44, 14]}}
  - {name: block-12, box: {min: [30, 52, 0], max: [44, 66, 32]}}
  - name: tower-13
    vertices:
      - [44.348, 85.243, 0]
      - [44.348, 85.243, 20]
      - [32.757, 88.348, 0]
      - [32.757, 88.348, 20]
      - [29.652, 76.757, 0]
      - [29.652, 76.757, 20]
      - [41.243, 73.652, 0]
      - [41.243, 73.652, 20]
  - {name: block-14, box: {min: [30, 96, 0], max: [44, 110, 16]}}
  - {name: block-20, box: {min: [52, 8, 0], max: [66, 22, 12]}}
  - {name: block-21, box: {min: [52, 30, 0], max: [66, 44, 28]}}
  - {name: block-22, box: {min: [52, 52, 0], max: [66, 66, 22]}}
  - {name: block-23, box: {min: [52, 74, 0], max: [66, 88, 34]}}
  - {name: block-24, box: {min: [52, 96, 0], max: [66, 110, 18]}}
  - {name: block-30, box: {min: [74, 8, 0], max: [88, 22, 30]}}
  - name: tower-31
    vertices:
      - [88.348, 41.243, 0]
      - [88.348, 41.243, 16]
      - [76.757, 44.348, 0]
      - [76.757, 44.348, 16]
      - [73.652, 32.757, 0]
      - [73.652, 32.757, 16]
      - [85.243, 29.652, 0]
      - [85.243, 29.652, 16]
  - {name: block-32, box: {min: [74, 52, 0], max: [88, 66, 26]}}
  - {name: block-33, box: {min: [74, 74, 0], max: [88, 88, 12]}}
  - {name: block-34, box: {min: [74, 96, 0], max: [88, 110, 22]}}
  - {name: block-40, box: {min: [96, 8, 0], max: [110, 22, 20]}}
  - {name: block-41, box: {min: [96, 30, 0], max: [110, 44, 34]}}
  - {name: block-42, box: {min: [96, 52, 0], max: [110, 66, 14]}}
  - {name: block-43, box: {min: [96, 74, 0], max: [110, 88, 28]}}
  - {name: block-44, box: {min: [96, 96, 0], max: [110, 110, 24]}}
disturbance: {force: [0.15, 0.1, 0.0]}
planning:
  enabled: true

