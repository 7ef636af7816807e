name: unknown-forest
description: >-
  A forest of 30 trunks (0.5-1.2 m across, 12 m tall) on a jittered 5 m grid, crossed
  twice at 1.5 m height.
plant: point-mass
mission:
  speed: 3.0
  detection_radius: 0.75
  waypoints: [[0, 0, 1.5], [40, 2, 1.5], [40, -8, 2.5], [0, -6, 1.5]]
environment: {min: [-4, -16, 0], max: [44, 14, 14]}
obstacles:
  - {name: tree-00, box: {min: [7.10, -11.32, 0], max: [8.06, -10.36, 12]}}
  - {name: tree-01, box: {min: [6.60, -5.29, 0], max: [7.35, -4.54, 12]}}
  - {name: tree-02, box: {min: [6.68, -0.25, 0], max: [7.20, 0.28, 12]}}
  - {name: tree-03, box: {min: [7.56, 3.69, 0], max: [8.12, 4.25, 12]}}
  - {name: tree-04, box: {min: [7.53, 10.49, 0], max: [8.11, 11.08, 12]}}
  - {name: tree-10, box: {min: [11.75, -10.28, 0], max: [12.92, -9.11, 12]}}
  - {name: tree-11, box: {min: [12.59, -5.84, 0], max: [13.78, -4.66, 12]}}
  - {name: tree-12, box: {min: [11.56, 0.51, 0], max: [12.26, 1.21, 12]}}
  - {name: tree-13, box: {min: [11.79, 3.72, 0], max: [12.50, 4.44, 12]}}
  - {name: tree-14, box: {min: [13.31, 8.78, 0], max: [14.21, 9.69, 12]}}
  - {name: tree-20, box: {min: [17.89, -10.75, 0], max: [18.78, -9.86, 12]}}
  - {name: tree-21, box: {min: [16.63, -6.38, 0], max: [17.27, -5.73, 12]}}
  - {name: tree-22, box: {min: [18.07, -0.53, 0], max: [18.79, 0.19, 12]}}
  - {name: tree-23, box: {min: [17.85, 4.53, 0], max: [18.56, 5.24, 12]}}
  - {name: tree-24, box: {min: [18.37, 10.14, 0], max: [19.04, 10.81, 12]}}
  - {name: tree-30, box: {min: [22.62, -10.50, 0], max: [23.73, -9.38, 12]}}
  - {name: tree-31, box: {min: [22.96, -6.10, 0], max: [24.14, -4.92, 12]}}
  - {name: tree-32, box: {min: [21.57, -0.71, 0], max: [22.60, 0.32, 12]}}
  - {name: tree-33, box: {min: [21.90, 4.71, 0], max: [22.43, 5.24, 12]}}
  - {name: tree-34, box: {min: [22.95, 10.18, 0], max: [23.85, 11.09, 12]}}
  - {name: tree-40, box: {min: [28.41, -10.94, 0], max: [29.39, -9.95, 12]}}
  - {name: tree-41, box: {min: [27.82, -5.22, 0], max: [28.64, -4.40, 12]}}
  - {name: tree-42, box: {min: [28.40, 0.65, 0], max: [29.23, 1.48, 12]}}
  - {name: tree-43, box: {min: [27.90, 3.45, 0], max: [28.89, 4.44, 12]}}
  - {name: tree-44, box: {min: [27.82, 10.65, 0], max: [28.89, 11.72, 12]}}
  - {name: tree-50, box: {min: [32.00, -10.76, 0], max: [32.97, -9.79, 12]}}
  - {name: tree-51, box: {min: [31.55, -5.40, 0], max: [32.16, -4.78, 12]}}
  - {name: tree-52, box: {min: [31.56, -1.58, 0], max: [32.60, -0.54, 12]}}
  - {name: tree-53, box: {min: [31.72, 4.01, 0], max: [32.50, 4.78, 12]}}
  - {name: tree-54, box: {min: [33.48, 8.59, 0], max: [34.30, 9.40, 12]}}
simulation: {max_time: 200}
