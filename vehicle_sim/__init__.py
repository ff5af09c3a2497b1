"""Simulated fixed-wing autopilots: vectorized airframe, autopilot logic, MAVLink server."""

__all__: list[str] = []
