"""The compiled in-process engine (numba kernels of law (41) and the baseline over the whole swarm),
its runner over a mission, and the kernel cache.

May import mission and the packages below ``gcs`` (swarm, vehicle_sim, protocol); nothing else of ``gcs``.
"""

__all__: list[str] = []
