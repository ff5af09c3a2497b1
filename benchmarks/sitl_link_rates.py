"""Messages per second per aircraft on the station's and a controller's link to an ``arduplane-sitl`` autopilot,
with the stream requests of before (SET_MESSAGE_INTERVAL only) and of now (REQUEST_DATA_STREAM ALL rate 0
first), over real UDP sockets against the simulator (``docs/protocol.md`` "Stream configuration").

Run: ``.venv/bin/python benchmarks/sitl_link_rates.py [--seconds S]`` (simulated seconds per measurement; the
simulator runs at 4 x real time). Prints one line per (link, requests): frames per simulated second and types.
"""

from __future__ import annotations

import argparse
import collections
import select
import socket
import time
from typing import Any

from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim

_GPI, _LPN, _ATT, _HUD, _ADSB = (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                 mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_VFR_HUD, mav.MAVLINK_MSG_ID_ADSB_VEHICLE)
# (link, interval requests (msgid, us)) as gcs/station/wire.py and gcs/controller/group.py send them
LINKS = {
    "station": [(_GPI, 1e5), (_ADSB, -1), (_ATT, -1), (_HUD, -1), (_LPN, -1)],
    "controller": [(_GPI, 1e5), (_ADSB, 1e5), (_LPN, -1), (_ATT, -1), (_HUD, 1e6)],
}


def measure(link: str, all_off: bool, seconds: float) -> tuple[float, int]:
    """Frames per simulated second from the autopilot on one link, and how many message types."""
    sim = VehicleSim(SimConfig(count=1, base_port=0, clock="realtime", speedup=4.0, profile="arduplane-sitl",
                               rate=10.0))
    sim.open()
    th = sim.start_background()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    enc, par = Encoder(255, 190), Parser(dialect=fwd)
    addr = ("127.0.0.1", sim.ports[0])

    def send(m: Any) -> None:
        sock.sendto(enc.encode(m), addr)

    def drain() -> list[Any]:
        out: list[Any] = []
        while True:
            try:
                out += par.feed(sock.recv(65535))
            except BlockingIOError:
                return out

    try:
        hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        send(hb)
        if all_off:
            send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 0, 0))
        for msgid, us in LINKS[link]:
            send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, us, 0, 0, 0, 0, 0))
        acks = 0
        deadline = time.monotonic() + 120
        while acks < len(LINKS[link]) and time.monotonic() < deadline:
            select.select([sock], [], [], 0.2)
            acks += sum(1 for m in drain() if m.get_type() == "COMMAND_ACK")
            send(hb)
        time.sleep(0.5)
        drain()
        counts: collections.Counter[str] = collections.Counter()
        frames, want, next_hb = -1, int(10 * seconds), 0.0
        while frames < want:  # the clock: GLOBAL_POSITION_INT at 10 Hz, one per telemetry frame
            if time.monotonic() > next_hb:
                send(hb)
                next_hb = time.monotonic() + 0.5
            select.select([sock], [], [], 0.2)
            for m in drain():
                if m.get_type() == "GLOBAL_POSITION_INT":
                    frames += 1
                    if frames == 0:
                        continue
                if frames >= 0 and m.get_type() != "COMMAND_ACK":
                    counts[m.get_type()] += 1
        return sum(counts.values()) / seconds, len(counts)
    finally:
        sock.close()
        sim.stop()
        th.join(timeout=10)
        sim.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args()
    for link in LINKS:
        for all_off in (False, True):
            rate, types = measure(link, all_off, a.seconds)
            how = "REQUEST_DATA_STREAM ALL 0 + intervals" if all_off else "intervals only (before)"
            print(f"{link:10s} {how:40s} {rate:6.1f} frames/s per aircraft, {types} types")


if __name__ == "__main__":
    main()
