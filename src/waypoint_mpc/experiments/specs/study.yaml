# The study's 26 runs (docs/scenarios.md §7), as a sweep spec: `waypoint-mpc reproduce`
# flies these runs (and writes the study's own report); `waypoint-mpc sweep study` flies
# them as a sweep (results.parquet, success rates). Run ids are the study's run names.
name: study
description: >-
  The study reproduced: sequences A1 ("side face") and A2 ("top face") at every reference
  speed and perception radius, and scenario B (roof inspection) with avoidance off and on.
parts:
  - name: A1
    description: sequence A1 ("side face")
    base: thesis-a1
    run_name: "a1-v{mission.speed:g}-beta{controller.perception_radius:g}"
    grid:
      mission.speed: [3.0, 4.0, 5.0]
      controller.perception_radius: [0.0, 0.1, 0.5, 1.0]
  - name: A2
    description: sequence A2 ("top face")
    base: thesis-a2
    run_name: "a2-v{mission.speed:g}-beta{controller.perception_radius:g}"
    grid:
      mission.speed: [3.0, 4.0, 5.0]
      controller.perception_radius: [0.0, 0.1, 0.5, 1.0]
  - name: B
    description: scenario B (roof inspection), avoidance off (beta = 0) and on
    base: roof-inspection
    run_name: "b-beta{controller.perception_radius:g}"
    grid:
      mission.speed: [4.0]
      controller.perception_radius: [0.0, 1.5]
