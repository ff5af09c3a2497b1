"""The group controller: law (41) over MAVLink for one group, the autopilot adapters, its MAVLink
parameters, and the host process that runs several controllers.

May import dashboard, report, engine, mission and the packages below ``gcs``; never station, insim or cli.
"""

__all__: list[str] = []
