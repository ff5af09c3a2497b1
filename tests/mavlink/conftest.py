"""Runs that several test modules check: built once per session (with pytest-xdist, the tests that use one are
kept on one worker by tests/conftest.py, so it is built once in all)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from run_helpers import fwswarm_run

MINI = Path(__file__).parent / "mini.yaml"
RUN_LIMIT = 600.0  # wall s for the run (measured: 60-190 s under a load average of 15-20 on 2 cores)


@pytest.fixture(scope="session")
def mini_lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """``fwswarm run mini.yaml`` with the defaults (lockstep, 18 aircraft, 50 s) and every tlog (test_run's
    test_outputs_are_readable reads the vehicles' telemetry; the trajectories do not depend on it): its folder
    and process."""
    out = tmp_path_factory.mktemp("mini-lockstep-run")
    return out, fwswarm_run(MINI, out, "--tlog", "all", timeout=RUN_LIMIT)
