"""The ``fwswarm`` commands: argument parsing, process start-up and exit codes (``main`` dispatches).

Top of the house: may import every other room of ``gcs`` and ``swarm``, ``vehicle_sim``, ``protocol``.
"""

__all__: list[str] = []
