"""The world the vehicle flies in: convex polytopic obstacles and the flight volume.

Nothing here knows about guidance, vehicles or simulation; every other layer builds on it.
"""
