"""Safety filter on the final command (swarm/safety.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs.engine.runner import run_mission
from gcs.mission.load import mission_from_mapping
from gcs.mission.schema import MissionError
from swarm.params import SafetyParams
from swarm.safety import command_margin_s, pack_safety_params, safety_filter_s
from vehicle_sim.airframe import AirframeLimits, limits_array


def _world(gap: float, heading_b: float = math.pi):
    """Two aircraft on the x axis, ``gap`` m apart; A flies east, B with ``heading_b``; both at 0.5 m/s."""
    pos = np.array([[0.0, 0.0], [gap, 0.0]])
    phi = np.array([0.0, heading_b])
    v = np.array([0.5, 0.5])
    vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    alive = np.ones(2, dtype=np.bool_)
    nb_ptr = np.array([0, 1, 2], dtype=np.int64)
    nb_idx = np.array([1, 0], dtype=np.int64)
    obs_c = np.zeros((0, 2))
    obs_r = np.zeros(0)
    lim = np.concatenate([limits_array(AirframeLimits()), pack_safety_params(SafetyParams(enabled=True), 0.2)])
    return pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim


def test_far_apart_the_command_is_untouched() -> None:
    pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim = _world(10.0)
    assert safety_filter_s(0, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, 0.1, -0.2, lim, lim[6:]) == (0.1,
                                                                                                                   -0.2)


def test_head_on_the_filter_turns_away_and_keeps_v_min() -> None:
    pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim = _world(1.2)
    sp = lim[6:]
    m_nom = command_margin_s(0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim, sp)
    assert m_nom < 0.0  # straight on: they meet within the 1 s horizon
    nv, npsi = safety_filter_s(0, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, 0.0, 0.0, lim, sp)
    assert abs(npsi) > 0.5  # a real turn
    m = command_margin_s(0, 0.0, 0.0, 0.0, 0.5, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim, sp)
    assert m > m_nom
    assert 0.5 + nv * sp[6] >= AirframeLimits().v_min - 1e-12  # never asks for less than v_min


def test_filter_in_a_mission_changes_only_what_it_must(tmp_path) -> None:
    tiny = {"name": "t", "seed": 3, "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
            "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
            "time": {"dt": 0.05, "t_end": 8.0, "log_every": 2}}
    m = mission_from_mapping(tiny)
    off = run_mission(m)
    quiet = run_mission(dataclasses.replace(m, safety=SafetyParams(enabled=True)))
    np.testing.assert_array_equal(off.log, quiet.log)  # nobody comes within 0.5 m: never triggers
    strict = run_mission(dataclasses.replace(m, safety=SafetyParams(enabled=True, d_uav=1.45)))
    assert not np.array_equal(off.log, strict.log)
    assert strict.min_separation >= off.min_separation - 1e-9


def test_safety_section_is_validated() -> None:
    with pytest.raises(MissionError, match="safety"):
        mission_from_mapping({"safety": {"n_turn": 1}}, "m.yaml")
    with pytest.raises(MissionError, match="safety.nope"):
        mission_from_mapping({"safety": {"nope": 1}}, "m.yaml")
    assert mission_from_mapping({"safety": {"enabled": True}}, "m.yaml").safety.enabled
