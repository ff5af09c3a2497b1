"""Light transmission model: sectors, selection, boundary set."""

import math

import numpy as np
import pytest

from swarm.ltm import fov_start, ltm_block_binary_s, ltm_eval, ltm_rays_s
from swarm.structure import paper_structure


def test_ideal_formation_has_exactly_40_middle_uavs():
    s = paper_structure()
    h = math.atan2(0.8, 0.6)
    middle = []
    for i in range(s.n_uav):
        t, _, pp, inb = ltm_eval(s.slot[i], h, np.delete(s.slot, i, 0), np.zeros(s.n_uav - 1))
        if not inb:
            middle.append(i)
            assert pp == 0.0
    assert len(middle) == 40
    assert set(s.local[middle]) == {4}  # the block centres


def test_free_uav_selects_heading_sector():
    t, k, pp, inb = ltm_eval([0, 0], 0.3, np.zeros((0, 2)), np.zeros(0))
    assert list(t) == [1] * 5 and k == 2 and pp == 1.0 and inb


def test_obstacle_ahead_blocks_front_sector_and_tie_breaks_left():
    t, k, pp, inb = ltm_eval([0, 0], 0.0, [[1.0, 0.0]], [0.2])
    assert list(t) == [1, 1, 0, 1, 1]
    assert k == 3  # +pi/3 (left) wins the tie with -pi/3, both runs have length 2
    assert pp == pytest.approx(0.4) and inb


def test_occluder_behind_is_in_blind_cone():
    t, *_ = ltm_eval([0, 0], 0.0, [[-1.0, 0.0]], [0.05])
    assert list(t) == [1] * 5


def test_out_of_range_occluders_ignored_and_continuous_mode():
    t, *_ = ltm_eval([0, 0], 0.0, [[3.0, 0.0]], [0.2], r_ltm=2.5)
    assert list(t) == [1] * 5
    t, k, pp, inb = ltm_eval([0, 0], 0.0, [[1.0, 0.0]], [0.2], mode="continuous")
    half = math.asin(0.2)
    assert t[2] == pytest.approx(1 - 2 * half / (math.pi / 3))
    assert inb


def test_literal_frame_sectors():
    # literal frame: FOV [-pi/3, 4pi/3] from heading; an occluder at +pi/2 is in sector 2
    t, k, pp, inb = ltm_eval([0, 0], 0.0, [[0.0, 1.0]], [0.05], frame="literal")
    assert t[2] == 0.0 and sum(t) == 4


def test_binary_fast_path_matches_angular_intervals():
    rng = np.random.default_rng(3)
    fov0 = fov_start("centred")
    rx, ry = np.empty(6), np.empty(6)
    for _ in range(300):
        heading = rng.uniform(-math.pi, math.pi)
        n = rng.integers(1, 6)
        occ = rng.uniform(-2.4, 2.4, (n, 2))
        rad = rng.uniform(0.05, 0.5, n)
        keep = np.hypot(occ[:, 0], occ[:, 1]) > rad + 0.05
        occ, rad = occ[keep], rad[keep]
        t, *_ = ltm_eval([0, 0], heading, occ, rad, r_ltm=10.0)
        blocked = np.zeros(5, dtype=bool)
        ltm_rays_s(heading, fov0, rx, ry)
        for (x, y), r in zip(occ, rad, strict=True):
            ltm_block_binary_s(x, y, r, rx, ry, blocked)
        assert list(t == 0) == list(blocked)
