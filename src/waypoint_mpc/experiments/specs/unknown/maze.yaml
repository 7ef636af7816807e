name: unknown-maze
description: >-
  A maze of five 8 m walls in a 40 x 30 m yard: the straight line crosses every wall,
  the way through turns at each.
plant: point-mass
mission:
  speed: 3.0
  detection_radius: 0.75
  waypoints: [[0, 0, 1.5], [36, 0, 1.5]]
environment: {min: [-3, -15, 0], max: [39, 15, 8]}
obstacles:
  - {name: wall-1, box: {min: [6, -15, 0], max: [7, 9, 8]}}
  - {name: wall-2, box: {min: [12, -9, 0], max: [13, 15, 8]}}
  - {name: wall-3, box: {min: [18, -15, 0], max: [19, 9, 8]}}
  - {name: wall-4, box: {min: [24, -9, 0], max: [25, 15, 8]}}
  - {name: wall-5, box: {min: [30, -15, 0], max: [31, 9, 8]}}
simulation: {max_time: 300}
