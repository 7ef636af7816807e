# Real air on random-world missions (docs/wind.md §8): both plants, Dryden turbulence from
# none to severe (MIL-F-8785C low altitude at 10 m, no mean wind), with and without a 3 m/s
# crosswind 1-cosine gust 8 s into the flight. Drag is on in every cell (a wind section is
# present), with the published coefficients; the controller is not told about the air.
# Three parts: the default controller (its thrust limit the tilt pyramid of 35 deg,
# docs/method.md §8.3: 4.9 N sideways at hover), the study's Table A thrust box (1 N
# sideways), and a thrust box of 5 N sideways (up to about 36 deg of tilt at hover), which
# separates the guidance's rejection of the air from the box's lack of authority. Paired
# seeds: repeat r flies the same world, and the same turbulence (the world's seed), in every
# cell of every part. `repeats` sizes it (20: 960 runs).
name: turbulence
description: >-
  Random-world missions in turbulence and gusts: success rate, collisions, minimum
  clearance and cross-track error against the MIL-F-8785C intensity, on both plants, with
  the default thrust limit (the tilt pyramid), the study's Table A box and a box of 5 N
  sideways.
set:
  - "wind.gusts=[{start: 8.0, duration: 3.0, amplitude: [0.0, 0.0, 0.0]}]"
worlds: {leg_class: crossing}
grid:
  plant: [quadrotor, point-mass]
  wind.turbulence.intensity: [none, light, moderate, severe]
  wind.gusts.0.amplitude.1: [0.0, 3.0]
repeats: 20
parts:
  - name: default
    description: the default controller (the tilt pyramid of 35 deg, 4.9 N sideways at hover)
  - name: table-a
    description: the study's thrust box (Table A, 1 N sideways)
    set:
      - "controller.thrust={min: [-1.0, -1.0, 2.0], max: [1.0, 1.0, 19.81]}"
  - name: box-5n
    description: a thrust box of 5 N sideways
    set:
      - "controller.thrust={min: [-5.0, -5.0, 2.0], max: [5.0, 5.0, 19.81]}"
