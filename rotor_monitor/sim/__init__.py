"""Simulation: a synthetic rig that speaks the vendor CAN protocol."""
