"""Rotordynamics finite-element model of engine and dynamometer drivelines (no ROS)."""
