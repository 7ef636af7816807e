"""Waypoint-based MPC guidance with polytopic obstacle avoidance for multirotor vehicles."""
