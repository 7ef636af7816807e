# Worlds the vehicle discovers as it flies (docs/unknown.md §6): random worlds on both
# plants with the map known, partial (10 % of the obstacles missing, 10 % moved 2 m) and
# unknown; the structured worlds of unknown/ (a forest, walls with a door and a window, a
# maze, a facade with a scaffold) the same way; and the 1,000-building city (unknown/city,
# seed 1) on the point mass. Every flight carries the VLP-16 on its default mount (pointed
# along the path, docs/unknown.md §1; the map's scan at its defaults: 2 Hz, one beam per
# 2 deg) and the default map settings (0.5 m voxels, unknown space free,
# replanning on). The verdict is judged against the true world.
name: unknown
description: >-
  Known, partial and unknown maps: random worlds on both plants, four structured worlds
  and a 1,000-building city, a VLP-16 and the online map at their defaults.
set:
  - sensors.range.preset=velodyne-vlp16
  - simulation.max_time=120
repeats: 1
run_name: "{part}-{plant}-{map.mode}"
parts:
  - name: random
    description: random worlds, the map known
    worlds: {n_obstacles: [3, 8], size: [40, 40, 20], leg_class: crossing}
    repeats: 20
    run_name: "{part}-{plant}-{map.mode}-r{repeat}"
    grid: {plant: [point-mass, quadrotor], map.mode: [known]}
  # The unknown map's cells, 50 repeats (issue 22's 98 % goal: one failure in 50 is 98 %).
  # The seeds are paired by repeat, so repeat r is the same world as in the known cells,
  # and the run names are those of the earlier 20-repeat cells.
  - name: random-unknown
    description: random worlds, the map unknown
    worlds: {n_obstacles: [3, 8], size: [40, 40, 20], leg_class: crossing}
    repeats: 50
    run_name: "random-{plant}-{map.mode}-r{repeat}"
    grid: {plant: [point-mass, quadrotor], map.mode: [unknown]}
  - name: random-partial
    description: random worlds, a map missing 10 % of the obstacles and 10 % moved 2 m
    worlds: {n_obstacles: [3, 8], size: [40, 40, 20], leg_class: crossing}
    repeats: 20
    run_name: "{part}-{plant}-r{repeat}"
    set: [map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
    grid: {plant: [point-mass, quadrotor]}
  - name: forest
    description: the forest, the map known or unknown
    base: unknown/forest.yaml
    grid: {plant: [point-mass, quadrotor], map.mode: [known, unknown]}
  - name: forest-partial
    description: the forest, 10 % missing and 10 % moved 2 m
    base: unknown/forest.yaml
    run_name: "{part}-{plant}"
    set: [map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
    grid: {plant: [point-mass, quadrotor]}
  - name: openings
    description: the walls with a door and a window, the map known or unknown
    base: unknown/openings.yaml
    grid: {plant: [point-mass, quadrotor], map.mode: [known, unknown]}
  - name: openings-partial
    description: the walls with a door and a window, 10 % missing and 10 % moved 2 m
    base: unknown/openings.yaml
    run_name: "{part}-{plant}"
    set: [map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
    grid: {plant: [point-mass, quadrotor]}
  - name: maze
    description: the maze, the map known or unknown
    base: unknown/maze.yaml
    grid: {plant: [point-mass, quadrotor], map.mode: [known, unknown]}
  - name: maze-partial
    description: the maze, 10 % missing and 10 % moved 2 m
    base: unknown/maze.yaml
    run_name: "{part}-{plant}"
    set: [map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
    grid: {plant: [point-mass, quadrotor]}
  - name: facade
    description: the facade and its scaffold, the map known or unknown
    base: unknown/facade.yaml
    grid: {plant: [point-mass, quadrotor], map.mode: [known, unknown]}
  - name: facade-partial
    description: the facade and its scaffold, 10 % missing and 10 % moved 2 m
    base: unknown/facade.yaml
    run_name: "{part}-{plant}"
    set: [map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
    grid: {plant: [point-mass, quadrotor]}
  - name: city
    description: the 1,000-building city (seed 1) on the point mass, known, partial and unknown
    base: unknown/city/city.yaml
    set: [simulation.max_time=1500]
    run_name: "{part}-{map.mode}"
    grid: {map.mode: [known, unknown]}
  - name: city-partial
    description: the city, 10 % of the buildings missing and 10 % moved 2 m
    base: unknown/city/city.yaml
    run_name: "{part}"
    set: [simulation.max_time=1500, map.mode=partial, map.missing_fraction=0.1, map.displaced_fraction=0.1]
