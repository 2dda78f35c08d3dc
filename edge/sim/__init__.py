"""Simulation: Gazebo SDF world, ray-cast RGB-D camera, MAVLink multirotor."""
