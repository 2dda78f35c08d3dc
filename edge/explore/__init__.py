"""Autonomous exploration: occupancy map, frontiers, viewpoints, ATSP tour, B-spline trajectory, planner."""
