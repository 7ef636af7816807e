name: unknown-facade
description: >-
  A facade inspection: a 30 m long, 20 m tall building with balconies and a scaffold
  tower standing off its face, inspected 3 m from the face at three heights.
plant: point-mass
mission:
  speed: 2.0
  detection_radius: 0.75
  waypoints: [[0, -6, 1.5], [30, -4, 4], [30, -4, 10], [0, -4, 10], [0, -4, 16], [30, -4, 16], [34, -8, 1.5]]
environment: {min: [-6, -14, 0], max: [38, 20, 24]}
obstacles:
  - {name: building, box: {min: [0, 0, 0], max: [30, 15, 20]}}
  - {name: balcony-1, box: {min: [4, -1.5, 6.5], max: [9, 0, 7]}}
  - {name: balcony-2, box: {min: [20, -1.5, 6.5], max: [25, 0, 7]}}
  - {name: balcony-3, box: {min: [12, -1.5, 12.5], max: [17, 0, 13]}}
  - {name: scaffold, box: {min: [14, -5, 0], max: [16, -3, 18]}}
simulation: {max_time: 300}
