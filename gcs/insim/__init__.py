"""Whole missions in one process: the MAVLink loopback (autopilots, station and controllers through
memory) and parallel sweeps over seeds and parameters.

May import station, controller, dashboard, report, engine, mission and the packages below ``gcs``.
"""

__all__: list[str] = []
