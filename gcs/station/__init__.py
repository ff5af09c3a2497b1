"""The ground station: the sans-I/O station (slots, planner, health, breakdowns), its MAVLink wire,
and the host process that runs it with its sockets, controllers, tlogs and dashboard.

May import controller, dashboard, report, engine, mission and the packages below ``gcs``; never cli or insim.
"""

__all__: list[str] = []
