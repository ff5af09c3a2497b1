"""``fwswarm vehicles --mission``: the autopilots start from the mission's seeded state."""

from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.mission.initial import initial_state
from gcs.mission.load import load_mission
from gcs.mission.vehicles import sim_config_from_mission
from vehicle_sim.config import parse_networks

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def test_config_matches_the_in_process_start():
    m = load_mission(MISSIONS / "paper-c-breakdown.yaml")
    cfg = sim_config_from_mission(m, base_port=0)
    pos, phi, v = initial_state(m)
    assert cfg.count == 360 and cfg.dt == m.time.dt
    np.testing.assert_array_equal(cfg.initial_pos, pos)
    np.testing.assert_array_equal(cfg.initial_phi, phi)
    nets = parse_networks(cfg.networks, cfg.count)
    assert len(nets) == 40 and all(len(r) == 9 for r in nets)
    failed = {i for i, _ in cfg.breakdown}
    assert len(failed) == 36 and all(t == m.breakdown.t for _, t in cfg.breakdown)  # the seed's realisation
    assert failed == set(np.flatnonzero(np.isin(m.structure.group, m.failed_groups())).tolist())
    b = sim_config_from_mission(load_mission(MISSIONS / "paper-b-obstacles.yaml"), base_port=0)
    assert len(b.obstacles) == 6


def test_cli_runs_a_mission_briefly_and_rejects_bad_input(tmp_path, capsys):
    assert main(["vehicles", "--mission", str(MISSIONS / "paper-b-obstacles.yaml"), "--base-port", "0",
                 "--duration", "0.3"]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.yaml"
    bad.write_text("time: {dt: -1}\n")
    assert main(["vehicles", "--mission", str(bad), "--base-port", "0", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "time.dt" in err and err.count("\n") == 1
    assert main(["vehicles", "--base-port", "0", "--duration", "0.1"]) == 2


def test_mission_turns_signing_on_from_a_named_environment_variable(tmp_path, monkeypatch):
    src = (MISSIONS / "paper-a-free.yaml").read_text()
    path = tmp_path / "signed.yaml"
    path.write_text(src + "\nmavlink: {signing_passphrase_env: FWSWARM_TEST_KEY}\n")
    m = load_mission(path)
    monkeypatch.delenv("FWSWARM_TEST_KEY", raising=False)
    with pytest.raises(ValueError, match="FWSWARM_TEST_KEY is not set"):
        sim_config_from_mission(m)
    monkeypatch.setenv("FWSWARM_TEST_KEY", "correct horse")
    assert sim_config_from_mission(m).signing_passphrase == "correct horse"
    assert sim_config_from_mission(load_mission(MISSIONS / "paper-a-free.yaml")).signing_passphrase is None
