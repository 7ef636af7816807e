# Obstacle speed (issue 21's sweeps; docs/moving.md §7): moving obstacles at a quarter of,
# half of, the same as and 1.5 times the vehicle's reference speed (their top speed: each
# obstacle draws its own in [0.25, 1] of it, world.random_moving). Paired: the same worlds
# and obstacle paths at every speed, only the speed along them changes.
# - single: one point-mass vehicle, 3 m/s, random crossing-leg worlds (3 to 15 static
#   obstacles) with 10 moving obstacles, the default controller; `repeats` worlds a speed.
# - fleet-*: 8 point-mass vehicles at 2 m/s in random world 0, 1 or 2 with 8 moving
#   obstacles, one part per world and speed, the scenarios beside this file, written by
#   `waypoint-mpc generate random --agents 8 --moving 8 --seed S --moving-speed F`.
name: moving-speed
description: >-
  Moving obstacles at 0.25, 0.5, 1 and 1.5 times the vehicle's speed: clean missions,
  collisions with moving obstacles (and how many could not be escaped), one vehicle in
  random worlds and a fleet of 8 in three random worlds.
repeats: 25
parts:
  - name: single
    worlds: {leg_class: crossing, n_moving: 10, moving_speed: 1.5}
    set: [plant=point-mass]
    grid:
      worlds.moving_speed: [0.75, 1.5, 3.0, 4.5]
  - {name: fleet-seed0-v0.25, base: fleet/random-8-seed0-v0.25.yaml, repeats: 1}
  - {name: fleet-seed0-v0.5, base: fleet/random-8-seed0-v0.5.yaml, repeats: 1}
  - {name: fleet-seed0-v1, base: fleet/random-8-seed0-v1.yaml, repeats: 1}
  - {name: fleet-seed0-v1.5, base: fleet/random-8-seed0-v1.5.yaml, repeats: 1}
  - {name: fleet-seed1-v0.25, base: fleet/random-8-seed1-v0.25.yaml, repeats: 1}
  - {name: fleet-seed1-v0.5, base: fleet/random-8-seed1-v0.5.yaml, repeats: 1}
  - {name: fleet-seed1-v1, base: fleet/random-8-seed1-v1.yaml, repeats: 1}
  - {name: fleet-seed1-v1.5, base: fleet/random-8-seed1-v1.5.yaml, repeats: 1}
  - {name: fleet-seed2-v0.25, base: fleet/random-8-seed2-v0.25.yaml, repeats: 1}
  - {name: fleet-seed2-v0.5, base: fleet/random-8-seed2-v0.5.yaml, repeats: 1}
  - {name: fleet-seed2-v1, base: fleet/random-8-seed2-v1.yaml, repeats: 1}
  - {name: fleet-seed2-v1.5, base: fleet/random-8-seed2-v1.5.yaml, repeats: 1}
