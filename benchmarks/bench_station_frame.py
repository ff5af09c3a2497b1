"""The ground station's work per lockstep frame, without sockets (issue 16): one frame's telemetry of every vehicle
network into the station by the batch path (``StationHost._read_vehicle`` + ``_flush_vehicles``) and by the
message-by-message path (``StationHost._on_vehicle``, what the station did before), closing the frame, and the
dashboard's group statuses. Best of ``--rounds`` per step, in microseconds (the machine's other work only adds).

    python benchmarks/bench_station_frame.py [MISSION] [--rounds 50]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from gcs.station.host import StationHost
from protocol.codec import Encoder
from protocol.connstr import parse_connection


def _host(mission: str, out: Path) -> StationHost:
    st = GroundStation(load_mission(mission), StationConfig(rate=20.0, lockstep=True))
    local = [int((st.group[:i] == st.group[i]).sum()) for i in range(st.n)]
    for i in range(st.n):
        st.identify(i, local[i] + 1, 0xB00000 + i)
    links = [parse_connection(f"udpout:127.0.0.1:{42000 + int(st.group[i])}#{local[i] + 1}") for i in range(st.n)]
    out.mkdir()
    host = StationHost(st, links, out, "lockstep", tlog="none")
    st.ctl_assigned[:] = True
    for g in range(st.n_groups):
        st.ctl_addr[g] = ("127.0.0.1", 9)  # (nobody listens: the ticks are sent and dropped)
    st.first_ticks()
    return host


def _frames(host: StationHost, n: int) -> list[list[tuple[int, bytes, tuple[str, int]]]]:
    """``n`` frames of every network's datagram (positions; heartbeats every 20th frame), as the simulator sends."""
    st, m = host.st, host.st.m
    local = [int((st.group[:i] == st.group[i]).sum()) for i in range(st.n)]
    enc = [Encoder(local[i] + 1, 1) for i in range(st.n)]
    q = st.slot + np.asarray(m.qr0)
    out = []
    for f in range(n):
        p = q + np.asarray(m.pr) * f / st.cfg.rate
        one = []
        for g in range(st.n_groups):
            parts = []
            for i in np.flatnonzero(st.group == g).tolist():
                if f % 20 == 0:
                    parts.append(enc[i].encode(mav.MAVLink_heartbeat_message(1, 3, 0, 15, 4, 3)))
                parts.append(enc[i].encode(mav.MAVLink_local_position_ned_message(
                    st.frame_ms(f), float(p[i, 1]), float(p[i, 0]), -100.0, 0.32, 0.24, 0.0)))
            one.append((g, b"".join(parts), ("127.0.0.1", 42000 + g)))
        out.append(one)
    return out


def _best(step: Callable[[int], None], rounds: int, before: Callable[[int], None] | None = None,
          after: Callable[[int], None] | None = None) -> float:
    """The shortest of ``rounds`` calls of ``step(k)`` (us); ``before(k)`` and ``after(k)`` run untimed around each."""
    best = float("inf")
    for k in range(rounds):
        if before is not None:
            before(k)
        t = time.perf_counter()
        step(k)
        best = min(best, time.perf_counter() - t)
        if after is not None:
            after(k)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission", nargs="?", default="missions/paper-b-obstacles.yaml")
    ap.add_argument("--rounds", type=int, default=50)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        batch, ref = _host(args.mission, Path(tmp) / "a"), _host(args.mission, Path(tmp) / "b")
        try:
            frames = _frames(batch, 3 * args.rounds)

            def by_batch(k: int) -> None:
                for g, data, addr in frames[k]:
                    batch._read_vehicle(g, data, addr, 0.0)
                batch._flush_vehicles()

            def by_message(k: int) -> None:
                for g, data, addr in frames[k]:
                    ref._on_vehicle(g, data, addr)

            def close(h: StationHost) -> Callable[[int], None]:
                return lambda k: h.st.close_frame(h.st.closed + 1, 1000.0)

            r = args.rounds
            rows = [("one frame's telemetry, batch path", _best(by_batch, r, after=close(batch))),
                    ("one frame's telemetry, message by message", _best(by_message, r, after=close(ref))),
                    ("close_frame", _best(close(batch), r, before=lambda k: by_batch(r + k))),
                    ("group_statuses (the dashboard)", _best(lambda k: batch.st.group_statuses(), args.rounds))]
        finally:
            batch.close()
            ref.close()
    print(f"{args.mission}: {batch.st.n} aircraft, {batch.st.n_groups} networks; best of {args.rounds}")
    for name, us in rows:
        print(f"  {name:44s} {us:9.1f} us")


if __name__ == "__main__":
    main()
