"""The terminal dashboard: the status snapshot the station publishes, its rendering and the map.

May import report, engine, mission and the packages below ``gcs``; never station, controller, insim or cli.
"""

__all__: list[str] = []
