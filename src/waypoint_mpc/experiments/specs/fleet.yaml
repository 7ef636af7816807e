# Fleets (docs/fleet.md §8): the antipodal swap on the point mass, 2 to 32 agents (one part
# per size, each a generated swap beside this file: `waypoint-mpc generate swap --agents N`),
# against the communication delay (every controller period, delays of 0 to 0.5 s: the
# default delay margin grows with it). A swap has no randomness: one run per cell.
name: fleet
description: >-
  The antipodal swap of 2, 8, 16 and 32 point-mass agents against the communication delay:
  success (every vehicle completed, none closer than the separation), least separation on
  the dense paths, mission time and per-agent step time.
grid:
  fleet.communication_delay_s: [0.0, 0.1, 0.2, 0.5]
parts:
  - name: swap-2
    base: fleet/swap-2.yaml
  - name: swap-8
    base: fleet/swap-8.yaml
  - name: swap-16
    base: fleet/swap-16.yaml
  - name: swap-32
    base: fleet/swap-32.yaml
