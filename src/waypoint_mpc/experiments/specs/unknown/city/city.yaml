name: unknown-city-1000
plant: point-mass
controller: {avoidance: separating, perception_radius: 2.0}
mission: {speed: 3, detection_radius: 1.0, waypoints: [[100, 100, 20], [500, 400, 20], [900, 300, 20], [800, 600, 20]]}
environment: {min: [0, 0, 0], max: [1000, 1000, 50]}
planning: {clearance: 1.13}
simulation: {max_time: 3000}
obstacles_file: city-obstacles.npz
