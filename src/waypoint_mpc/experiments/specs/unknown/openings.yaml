name: unknown-openings
description: >-
  Two walls across the way, 12 m high, one with a door (2.5 m wide) and one with a window
  (2.5 m square, 3 m up), each off the straight line.
plant: point-mass
mission:
  speed: 3.0
  detection_radius: 0.75
  waypoints: [[0, 0, 1.5], [30, 0, 1.5]]
environment: {min: [-3, -15, 0], max: [33, 15, 14]}
obstacles:
  - {name: wall-a-left, box: {min: [10, -15, 0], max: [11, 2, 12]}}
  - {name: wall-a-right, box: {min: [10, 4.5, 0], max: [11, 15, 12]}}
  - {name: wall-a-lintel, box: {min: [10, 2, 3], max: [11, 4.5, 12]}}
  - {name: wall-b-left, box: {min: [20, -15, 0], max: [21, -5.5, 12]}}
  - {name: wall-b-right, box: {min: [20, -3, 0], max: [21, 15, 12]}}
  - {name: wall-b-sill, box: {min: [20, -5.5, 0], max: [21, -3, 3]}}
  - {name: wall-b-lintel, box: {min: [20, -5.5, 5.5], max: [21, -3, 12]}}
simulation: {max_time: 200}
