"""Run outputs: Table I indicators, metrics.json and trajectory files, figures, held-out statistics,
and the diff of two runs.

May import engine, mission and the packages below ``gcs``; never dashboard, controller, station, insim or cli.
"""

__all__: list[str] = []
