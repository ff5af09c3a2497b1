"""Missions: the schema and its validation, loading YAML, the scale transform, and the vehicles and
initial state a mission defines.

The bottom room of ``gcs``: imports only swarm, vehicle_sim and protocol.
"""

__all__: list[str] = []
