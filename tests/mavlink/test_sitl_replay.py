"""Replay of what 18 real ArduPlane SITL instances sent the ground station (``tests/data/arduplane-sitl-run``)
through the station's own receive path (:meth:`gcs.station.wire.StationWire.on_vehicle_data`).

The recording has no sequence gap on any aircraft, so the station must report no loss; it counts every frame
by message id, so its counts must be pymavlink's (the ``ardupilotmega`` dialect, as ``mavlogdump.py --dialect
ardupilotmega`` counts them); and it decodes only the messages it uses.
"""

from __future__ import annotations

import collections
import gzip
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from gcs.station.wire import StationWire, message_name, station_msgids, vehicle_link_stats
from protocol.tlog import iter_tlog_records

DATA = Path(__file__).parent.parent / "data" / "arduplane-sitl-run"
PER_NETWORK = 9
GCS = (255, 190)


@pytest.fixture(scope="module")
def tlogs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The two recorded tlogs, decompressed."""
    d = tmp_path_factory.mktemp("sitl-run")
    out = []
    for net in (0, 1):
        p = d / f"net-{net:02d}.tlog"
        p.write_bytes(gzip.decompress((DATA / f"net-{net:02d}.tlog.gz").read_bytes()))
        out.append(p)
    return out


def _pymavlink_counts(path: Path) -> collections.Counter[tuple[int, str]]:
    """(sysid, message name) -> messages from the autopilots (component 1), read by pymavlink's ardupilotmega."""
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out: collections.Counter[tuple[int, str]] = collections.Counter()
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA" and msg.get_srcComponent() == 1:
            out[(msg.get_srcSystem(), msg.get_type())] += 1
    return out


def _replay(tlogs: list[Path]) -> tuple[GroundStation, StationWire, int]:
    """Feed every frame the station received (everything but its own 255/190) into a station, as its links
    delivered them: runs of consecutive frames of one aircraft become one read. Frames of the controllers that
    ArduPilot routed onto SERIAL0 (250/191) go to the link of the aircraft heard last."""
    mission = load_mission(DATA / "mission.yaml")
    st = GroundStation(mission, StationConfig(rate=10.0, lockstep=False))
    sent: list[tuple[int, Any]] = []
    wire = StationWire(st, lambda i, m: sent.append((i, m)), lambda g, m: None, latency_probes=False)
    frames = 0
    for net, path in enumerate(tlogs):
        link, run = -1, b""
        for _, frame in iter_tlog_records(path):
            sysid, compid = (frame[5], frame[6]) if frame[0] == 0xFD else (frame[3], frame[4])
            if (sysid, compid) == GCS:
                continue
            i = net * PER_NETWORK + sysid - 1 if compid == 1 else link
            if i != link and run:
                wire.on_vehicle_data(link, run)
                run = b""
            link = i
            run += frame
            frames += 1
        if run:
            wire.on_vehicle_data(link, run)
    # what the station sent in reply: on each aircraft's AUTOPILOT_VERSION, its streams, the defaults off first
    for i in range(st.n):
        mine = [m for k, m in sent if k == i]
        assert [m.get_type() for m in mine] == ["REQUEST_DATA_STREAM"] + ["COMMAND_LONG"] * 5
        assert (mine[0].req_stream_id, mine[0].req_message_rate, mine[0].start_stop) == (0, 0, 0)
        assert (mine[1].command, mine[1].param1, mine[1].param2) == (511, 33, 1e5)  # GLOBAL_POSITION_INT, 10 Hz
        assert all(m.command == 511 and m.param2 == -1 for m in mine[2:])
    return st, wire, frames


def test_replay_of_real_arduplane_traffic_counts_no_loss_and_every_message(tlogs: list[Path]) -> None:
    st, wire, frames = _replay(tlogs)
    assert st.n == 18
    # every aircraft identified itself from its own frames
    assert st.sysid.tolist() == [k % PER_NETWORK + 1 for k in range(18)]
    assert st.known.all()
    recv, lost = st.vlink.take()
    expected: collections.Counter[tuple[int, int, str]] = collections.Counter()
    for net, path in enumerate(tlogs):
        for (sysid, name), c in _pymavlink_counts(path).items():
            expected[(net, sysid, name)] += c
    got: collections.Counter[tuple[int, int, str]] = collections.Counter()
    for i, counts in enumerate(wire.rx_counts):
        for (sysid, compid, msgid), c in counts.items():
            if compid == 1:
                got[(i // PER_NETWORK, sysid, message_name(msgid))] += c
    assert got == expected
    # the link lost nothing, and every frame of every aircraft was counted for it
    assert lost.tolist() == [0] * 18
    per_aircraft = [sum(c for (n, s, _), c in expected.items() if n * PER_NETWORK + s - 1 == i) for i in range(18)]
    assert recv.tolist() == per_aircraft
    assert min(per_aircraft) > 4900
    assert wire.msgs_in == frames
    # ArduPilot's own messages are known by name (none is counted as MSG_<id>)
    names = {name for (_, _, name) in got}
    assert {"AHRS", "AHRS2", "MEMINFO", "SIMSTATE", "WIND", "AOA_SSA", "ESC_TELEMETRY_1_TO_4"} <= names
    assert not any(n.startswith("MSG_") for n in names)
    assert len(names) == 37
    # only what the station uses was decoded: with mavlink.position global, 6 message types
    wanted = station_msgids(st.position_msgid)
    decoded = sum(c for counts in wire.rx_counts for (_, comp, msgid), c in counts.items()
                  if comp == 1 and msgid in wanted)
    kept = sum(s.kept for s in wire.sift)
    assert kept >= decoded  # (+ the controllers' heartbeats routed onto the port)
    assert sum(s.dropped for s in wire.sift) == frames - kept
    assert sum(s.garbage_bytes for s in wire.sift) == 0
    stats = vehicle_link_stats(st, wire)
    assert stats["vehicle_link_packets_lost"] == 0
    assert stats["vehicle_messages_by_type"]["GLOBAL_POSITION_INT"] == sum(
        c for (_, _, n), c in expected.items() if n == "GLOBAL_POSITION_INT")
    # and what it dropped unread is the 1 Hz streams: about 28 of every 38 frames per aircraft
    share = stats["vehicle_frames_dropped_unread"] / frames
    assert 0.6 < share < 0.8, share


def test_a_gap_in_frames_the_station_does_not_decode_is_still_a_loss(tlogs: list[Path]) -> None:
    """Remove every 50th frame of one message nobody decodes (AHRS) from aircraft 3's frames: exactly those
    are lost on its link, and nothing on the others."""
    mission = load_mission(DATA / "mission.yaml")
    st = GroundStation(mission, StationConfig(rate=10.0, lockstep=False))
    wire = StationWire(st, lambda i, m: None, lambda g, m: None, latency_probes=False)
    ahrs = 163
    removed = 0
    k = 0
    for _, frame in iter_tlog_records(tlogs[0]):
        if frame[0] != 0xFD or frame[6] != 1:
            continue
        i = frame[5] - 1
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        if i == 3 and msgid == ahrs:
            k += 1
            if k % 50 == 0:
                removed += 1
                continue
        wire.on_vehicle_data(i, frame)
    _, lost = st.vlink.take()
    assert removed >= 2
    assert lost[:PER_NETWORK].tolist() == [removed if i == 3 else 0 for i in range(PER_NETWORK)]
    assert np.all(lost[PER_NETWORK:] == 0)
