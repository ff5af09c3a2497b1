"""Ground station: missions, in-process runner, slot assignment, controllers, reports, CLI."""

__all__: list[str] = []
