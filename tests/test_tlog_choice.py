"""``--tlog all|station|none``: what the ground station records in ``tlog/``, and the line that says how much was
written where. The station host opens real sockets here but flies nothing."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from gcs.station.host import StationHost, written_summary
from protocol.codec import Encoder
from protocol.connstr import parse_connection
from protocol.tlog import iter_tlog_records

MINI = Path(__file__).resolve().parent / "mavlink" / "mini.yaml"


def _host(out: Path, tlog: str) -> StationHost:
    st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
    vehicles = [parse_connection(f"udpout:127.0.0.1:{40000 + i}") for i in range(st.n)]
    return StationHost(st, vehicles, out, "lockstep", tlog=tlog)


def _records(path: Path) -> int:
    return sum(1 for _ in iter_tlog_records(path))


@pytest.mark.parametrize("tlog", ["all", "station", "none"])
def test_tlog_choice_records_what_it_says(tmp_path: Path, tlog: str) -> None:
    host = _host(tmp_path, tlog)
    try:
        host.send_vehicle(3, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        telemetry = Encoder(1, 1).encode(mav.MAVLink_local_position_ned_message(50, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0))
        host._on_vehicle_data(3, int(host.st.group[3]), telemetry)  # the vehicles' telemetry, as received
    finally:
        host.close()
    net = tmp_path / "tlog" / f"net-{int(host.st.group[3]):02d}.tlog"
    if tlog == "none":
        assert not (tmp_path / "tlog").exists()
    else:
        assert (tmp_path / "tlog" / "controllers.tlog").exists()
        assert _records(net) == (2 if tlog == "all" else 1)  # station: only what it sent
    line = written_summary(tmp_path, tlog)
    assert line.startswith("fwswarm gcs: wrote ") and f"of tlogs (--tlog {tlog}) in {tmp_path / 'tlog'}" in line


def test_unknown_tlog_choice_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="--tlog must be one of all, station, none"):
        _host(tmp_path, "some")


def test_written_summary_counts_outputs_tlogs_and_logs(tmp_path: Path) -> None:
    (tmp_path / "tlog").mkdir()
    (tmp_path / "logs").mkdir()
    (tmp_path / "tlog" / "net-00.tlog").write_bytes(bytes(2_500_000))
    (tmp_path / "logs" / "gcs.log").write_bytes(bytes(3_000))
    (tmp_path / "trajectory.npz").write_bytes(bytes(150_000))
    assert written_summary(tmp_path, "all") == (
        f"fwswarm gcs: wrote 0.1 MB of outputs in {tmp_path}, 2.5 MB of tlogs (--tlog all) in {tmp_path / 'tlog'}, "
        f"3 kB of logs in {tmp_path / 'logs'}")


def test_outputs_of_a_flight_that_recorded_nothing(tmp_path: Path) -> None:
    """A flight that ends before its first record (the vehicles never started the clock) still writes its
    metrics.json, with what is known and a note, instead of failing on the empty log."""
    import json

    from gcs.station.host import write_outputs

    st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
    doc = write_outputs(st, tmp_path, wall_time_s=42.0, figures=True, extra={"outcome": "no frame"})
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk == doc
    assert doc["records"] == 0 and doc["outcome"] == "no frame" and "no frame was recorded" in doc["note"]
    assert not (tmp_path / "trajectory.npz").exists()
