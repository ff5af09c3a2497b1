"""Simulated fixed-wing autopilots: vectorized airframe, autopilot logic, MAVLink server.

Modules (nothing is imported here, so ``import vehicle_sim`` stays cheap):

* :mod:`vehicle_sim.airframe` -- unicycle model (45), conversion (50), saturation (12)-(13).
* :mod:`vehicle_sim.config` -- :class:`SimConfig`, networks (system-id namespaces), identity.
* :mod:`vehicle_sim.vparams` -- the parameter table (AIRSPEED_MIN/MAX, GUID_*, ADSB_LIST_*, SR0_*).
* :mod:`vehicle_sim.autopilot` -- :class:`Fleet`: state arrays, modes, failsafe, breakdown, collisions.
* :mod:`vehicle_sim.telemetry` -- per-peer stream rates, message builders, batch encoding, traffic.
* :mod:`vehicle_sim.core` -- :class:`AutopilotCore`: sans-I/O MAVLink message handling.
* :mod:`vehicle_sim.clock` -- :class:`LockstepClock`: what holds the simulated clock.
* :mod:`vehicle_sim.server` -- :class:`VehicleSim`: one UDP endpoint per aircraft, clocks.
* :mod:`vehicle_sim.cli` -- ``fwswarm vehicles``.
* :mod:`vehicle_sim.testing` -- :class:`EchoController` and pymavlink client helpers.
"""

__all__: list[str] = []
