"""Simulated autopilots (ArduCopter and PX4 personalities) and their MAVLink endpoints."""
