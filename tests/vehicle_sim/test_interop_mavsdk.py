"""Interop: MAVSDK 4.1 (PyPI ``mavsdk``, the native ctypes binding to libcmavsdk, sync API) as a ground
station against one simulated aircraft among several.

MAVSDK connects with ``udpout://`` and sends its GCS heartbeats first; the simulated endpoint learns
the peer from them (the sim never sends to an address it has not heard). Checked: autopilot
discovery (compid 1) with system id, ArduPilot autopilot and fixed-wing vehicle type; position
callbacks near the mission origin; health incl. home position; armed state; ``Action.arm()``
(COMMAND_LONG ARM_DISARM, ACKed to the requester); parameter read by name (PARAM_REQUEST_READ); flight
modes: ``Action.hold()`` / ``return_to_launch()`` (DO_SET_MODE LOITER / RTL) decoded back as HOLD /
RETURN_TO_LAUNCH.

Known MAVSDK 4.1.0 gap (not a sim bug, ``mavlink.md`` §1.9): ``Telemetry.flight_mode()`` has no
mapping for ArduPlane GUIDED/FBWA/FBWB and reports UNKNOWN, which this test pins.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle
from mavsdk.plugins.action import Action, ActionResult
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from protocol import frames
from vehicle_sim.autopilot import PlaneMode

WALL_LIMIT = 45.0


def _wait(cond: Callable[[], Any], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return bool(cond())


@pytest.fixture
def sdk() -> Iterator[list[Any]]:
    """Objects to destroy after the test (plugins first, the Mavsdk instance last)."""
    owned: list[Any] = []
    yield owned
    for obj in reversed(owned):
        try:
            obj.destroy()
        except Exception:  # noqa: BLE001 - best-effort teardown of a native library
            pass


def test_mavsdk_connects_reads_telemetry_arms_and_switches_modes(sim_factory, sdk):
    t0 = time.monotonic()
    sim = sim_factory(count=3, clock="realtime", initial_armed=False)
    k = 2  # the aircraft MAVSDK talks to
    sysid = int(sim.core.fleet.ident.sysid[k])

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.append(m)
    assert int(m.add_any_connection(f"udpout://127.0.0.1:{sim.ports[k]}")) == 0  # ConnectionResult.SUCCESS
    system = m.first_autopilot(10.0)
    assert system is not None, "MAVSDK found no autopilot within 10 s"
    assert system.get_system_id() == sysid
    assert system.has_autopilot() and system.is_connected()
    assert system.autopilot_type() == Autopilot.ARDUPILOT
    assert system.vehicle_type() == Vehicle.FIXED_WING

    tel = Telemetry(system)
    sdk.append(tel)
    positions: list[Any] = []
    lock = threading.Lock()

    def on_position(p: Any, _ud: Any) -> None:
        with lock:
            positions.append(p)

    handle = tel.subscribe_position(on_position)
    assert _wait(lambda: len(positions) >= 5, 10.0), f"{len(positions)} position callbacks"
    tel.unsubscribe_position(handle)
    with lock:
        p = positions[-1]
    o = sim.config.origin
    east, north = frames.latlon_to_enu([p.latitude_deg, p.longitude_deg], o)[:2]
    true_e, true_n = sim.core.fleet.s.pos[k]
    assert math.hypot(east - true_e, north - true_n) < 5.0  # the aircraft's position (it moves ~1 m/s)
    assert math.hypot(east, north) < 200.0  # near the mission origin
    assert abs(p.relative_altitude_m - sim.config.altitude) < 0.5
    assert abs(p.absolute_altitude_m - (o.alt0 + sim.config.altitude)) < 0.5

    assert _wait(lambda: tel.health_all_ok(), 10.0), tel.health()  # needs SYS_STATUS bits + HOME_POSITION
    assert tel.health().is_armable
    assert tel.armed() is False
    # MAVSDK 4.1.0 does not map ArduPlane GUIDED to a Telemetry.FlightMode (mavlink.md §1.9)
    assert int(sim.core.fleet.s.mode[k]) == PlaneMode.GUIDED
    assert tel.flight_mode() == FlightMode.UNKNOWN

    param = Param(system)
    sdk.append(param)
    assert param.get_param_float("AIRSPEED_MAX") == pytest.approx(sim.core.fleet.params.get(k, "AIRSPEED_MAX"),
                                                                  rel=1e-6)

    action = Action(system)
    sdk.append(action)
    assert action.arm() == ActionResult.SUCCESS
    assert bool(sim.core.fleet.s.armed[k]) and not sim.core.fleet.s.armed[:k].any()
    assert _wait(lambda: tel.armed(), 5.0)

    assert action.hold() == ActionResult.SUCCESS  # FlightMode Hold -> ArduPlane LOITER
    assert int(sim.core.fleet.s.mode[k]) == PlaneMode.LOITER
    assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 5.0), tel.flight_mode()
    assert action.return_to_launch() == ActionResult.SUCCESS
    assert int(sim.core.fleet.s.mode[k]) == PlaneMode.RTL
    assert _wait(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5.0), tel.flight_mode()

    st = sim.stats()
    assert st["bad_crc"] == 0 and st["wrong_target"] == 0 and st["truncated"] == 0
    assert time.monotonic() - t0 < WALL_LIMIT
