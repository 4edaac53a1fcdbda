"""Synthetic driving world: geometry, rendering and the raw-format (nuScenes/RobotCar) writers."""
