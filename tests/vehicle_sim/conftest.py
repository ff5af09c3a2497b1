"""Shared fixtures: a simulator on free loopback ports run in a background thread."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim


@pytest.fixture
def sim_factory() -> Iterator[Callable[..., VehicleSim]]:
    """Build, open and start a VehicleSim in a thread (stopped and closed after the test)."""
    started: list[tuple[VehicleSim, Any]] = []

    def make(start: bool = True, **kw: Any) -> VehicleSim:
        kw.setdefault("count", 1)
        kw.setdefault("base_port", 0)
        kw.setdefault("clock", "realtime")
        kw.setdefault("speedup", 1.0)
        sim = VehicleSim(SimConfig(**kw))
        sim.open()
        th = sim.start_background() if start else None
        started.append((sim, th))
        return sim

    yield make
    for sim, th in started:
        sim.stop()
        if th is not None:
            th.join(timeout=10)
        sim.close()
