"""``fwswarm sitl-lines``: one SITL start line per aircraft whose home is the aircraft's place in the layout."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from gcs.cli.sitl import sitl_instances, sitl_lines, sitl_params, write_param_file
from gcs.mission.load import load_mission
from gcs.mission.vehicles import sim_config_from_mission
from gcs.station.core import StationConfig
from gcs.station.host import expand_vehicle_args
from protocol import frames

ROOT = Path(__file__).resolve().parents[1]
GROUND = ROOT / "tests" / "mavlink" / "sitl-ground.yaml"
FIELD = ROOT / "missions" / "arduplane-field.yaml"


def test_homes_are_the_missions_layout_on_its_origin() -> None:
    for path in (GROUND, FIELD):
        m = load_mission(path)
        cfg = sim_config_from_mission(m)
        inst = sitl_instances(m, 6000)
        assert [x.i for x in inst] == list(range(m.n_uav))
        origin = StationConfig().origin
        ll = np.array([[float(v) for v in x.home.split(",")[:2]] for x in inst])
        back = frames.latlon_to_enu(ll, origin)
        assert np.abs(back - np.asarray(cfg.initial_pos)).max() < 0.02  # 7 decimals of a degree: ~1 cm
        hdg = np.array([x.heading for x in inst])
        want = (90.0 - np.degrees(np.asarray(cfg.initial_phi))) % 360.0
        assert np.abs(hdg - want).max() < 1e-9
        if m.mavlink_start == "ground":  # lined up along the route
            assert np.allclose(hdg, (90.0 - math.degrees(math.atan2(m.pr[1], m.pr[0]))) % 360.0)
        assert [x.sysid for x in inst] == (m.structure.local + 1).tolist()
        assert [x.port for x in inst] == [6000 + 10 * i for i in range(m.n_uav)]
        assert all(x.alt == origin.alt0 for x in inst)


def test_lines_and_the_gcs_line_agree() -> None:
    m = load_mission(GROUND)
    lines = sitl_lines(m, str(GROUND))
    sv = [ln for ln in lines if ln.startswith("sim_vehicle.py")]
    bins = [ln for ln in lines if ln.startswith("arduplane ")]
    assert len(sv) == len(bins) == 18
    for i, (a, b) in enumerate(zip(sv, bins, strict=True)):
        home = re.search(r"--custom-location=(\S+)", a).group(1)  # type: ignore[union-attr]
        assert f"-I{i} " in a and f"--instance {i} " in b and f"--home {home} " in b
        sysid = int(m.structure.local[i]) + 1
        # ArduPlane 4.7 answers -P SYSID_THISMAV=N with "Unknown parameter" (it is MAV_SYSID there) and 4.6 does
        # not know MAV_SYSID: the system id goes as --sysid, which both releases' binary and sim_vehicle.py take
        assert b.endswith(f" --sysid {sysid} --serial0 tcp:0") and f" --sysid {sysid} " in a  # no boot wait
        assert "SYSID_THISMAV" not in a + b and "MAV_SYSID" not in a + b and " -P " not in b
        # every start line names the parameter file, after ArduPilot's own plane.parm
        assert "--defaults plane.parm,fwswarm-sitl.parm " in b and a.endswith("--add-param-file=fwswarm-sitl.parm")
    gcs = lines[-1].split()
    assert gcs[:3] == ["fwswarm", "gcs", str(GROUND)] and gcs[3] == "--vehicles"
    conns = expand_vehicle_args(gcs[4:])
    assert len(conns) == 18 and [c.port for c in conns] == [5760 + 10 * i for i in range(18)]


def test_cli_prints_them_and_refuses_a_bad_mission(tmp_path: Path) -> None:
    pf = str(tmp_path / "p.parm")
    ok = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sitl-lines", str(GROUND), "--tcp-base", "7000",
                         "--param-file", pf], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and ok.stdout.splitlines() == sitl_lines(load_mission(GROUND), str(GROUND),
                                                                         tcp_base=7000, param_file=pf)
    bad = tmp_path / "bad.yaml"
    bad.write_text(GROUND.read_text().replace("start: ground", "start: runway"))
    no = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sitl-lines", str(bad)], capture_output=True, text=True,
                        timeout=60)
    assert no.returncode == 2 and no.stdout == ""
    assert len(no.stderr.strip().splitlines()) == 1 and "mavlink.start" in no.stderr


def test_param_file_holds_what_the_mission_needs(tmp_path: Path) -> None:
    ground = load_mission(GROUND)
    field = load_mission(FIELD)
    got = {n: v for n, v, _ in sitl_params(ground)}
    assert got["AIRSPEED_MIN"] == ground.airframe.v_min == 10.0 and got["AIRSPEED_MAX"] == ground.airframe.v_max == 30.0
    assert got["AIRSPEED_CRUISE"] == 22.0 and got["ROLL_LIMIT_DEG"] == 65.0 and got["FS_GCS_ENABL"] == 0.0
    assert got["FLTMODE_CH"] == 0.0  # a ground start: no RC mode switch may undo the controllers' TAKEOFF / GUIDED
    assert "FLTMODE_CH" not in {n for n, _, _ in sitl_params(field)}  # the air start leaves the switch alone
    assert got["TKOFF_DIST"] == 500.0  # the take-off climbs straight on, no loiter before GUIDED (ArduPlane's maximum)
    assert "TKOFF_DIST" not in {n for n, _, _ in sitl_params(field)}
    path = tmp_path / "g.parm"
    write_param_file(ground, str(path))
    rows = [ln.split("#")[0].split() for ln in path.read_text().splitlines()]
    table = {r[0]: float(r[1]) for r in rows if r}
    assert table == got
    # names both ArduPlane 4.6 and 4.7 know (ArduPilot's parameter names, no renamed ones)
    assert not set(table) & {"SYSID_THISMAV", "MAV_SYSID", "ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "LIM_ROLL_CD",
                             "TRIM_ARSPD_CM"}


def test_cli_writes_the_param_file_it_names(tmp_path: Path) -> None:
    path = tmp_path / "sitl.parm"
    ok = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sitl-lines", str(GROUND), "--param-file", str(path)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    starts = [ln for ln in ok.stdout.splitlines() if ln.startswith(("arduplane ", "sim_vehicle.py"))]
    assert len(starts) == 36 and all(str(path) in ln for ln in starts)
    assert "FS_GCS_ENABL 0" in path.read_text()
    bad = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sitl-lines", str(GROUND), "--param-file",
                          str(tmp_path / "no" / "such" / "x.parm")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stdout == "" and len(bad.stderr.strip().splitlines()) == 1
    assert "--param-file" in bad.stderr
