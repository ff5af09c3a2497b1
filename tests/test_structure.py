"""Structure matrix, checkerboard, slot offsets and topology (42)."""

import numpy as np
import pytest

from swarm import structure as st


def test_paper_instance_geometry():
    s = st.paper_structure()
    assert s.n_uav == 360 and s.n_groups == 40
    assert s.extent == pytest.approx((43.5, 34.5))
    d = np.linalg.norm(s.slot[:, None] - s.slot[None], axis=-1)
    same = s.group[:, None] == s.group[None]
    np.fill_diagonal(d, np.inf)
    assert d[same].min() == pytest.approx(1.5)
    assert d[~same].min() == pytest.approx(1.5 * np.sqrt(2), abs=1e-4)  # 2.1213 m, diagonal block corners


def test_checkerboard_and_reserved_b11():
    s = st.paper_structure()
    for l, k in s.block.tolist():
        assert (l + k) % 2 == 1
    assert (1, 1) in st.reserved_blocks(s)
    assert len(st.reserved_blocks(s)) == 40
    with pytest.raises(ValueError, match="even"):
        st.build_structure((3, 3, 3), (3, 3), 1.5, 1.5)


def test_slot_offsets_follow_global_indices():
    s = st.build_structure((2, 3), (4, 1), 1.0, 2.0)
    # slot x from the global column, y from the global row, relative to element (1,1)
    np.testing.assert_allclose(s.slot[:, 0], (s.col - 1) * 1.0)
    np.testing.assert_allclose(s.slot[:, 1], (s.row - 1) * 2.0)
    xi = st.structure_matrix(s)
    assert xi.shape == (5, 5, 2)
    assert np.all(xi[0, 0] == 0)  # B_11 reserved
    i = 3
    assert tuple(xi[s.row[i] - 1, s.col[i] - 1]) == (s.col[i] - 1, s.row[i] - 1)


def test_laplacian_42_recovered_from_row_major_numbering():
    lap = st.laplacian_42(3, 3)
    expected_edges = {(0, 1), (1, 2), (3, 4), (4, 5), (6, 7), (7, 8),
                      (0, 3), (3, 6), (1, 4), (4, 7), (2, 5), (5, 8),
                      (0, 4), (1, 5), (3, 7), (4, 8)}
    assert set(st.block_edges(3, 3)) == expected_edges
    assert np.allclose(lap, lap.T) and np.allclose(lap.sum(axis=1), 0)
    assert list(np.diag(lap).astype(int)) == [3, 4, 2, 4, 6, 4, 2, 4, 3]
    ev = np.sort(np.linalg.eigvalsh(lap))
    np.testing.assert_allclose(ev, [0, 1, 2.144, 2.268, 4, 4.678, 5, 5.732, 7.177], atol=1e-3)


def test_member_lists_pair_distances_and_adjacency():
    s = st.paper_structure()
    ml = st.member_lists(s)
    assert np.all(np.diff(ml.ptr) == 8)  # all 8 mates within r_alpha = 10 m
    assert ml.adj.sum() == 40 * 16 * 2  # 16 undirected edges per group
    dist = np.linalg.norm(s.slot[np.repeat(np.arange(360), 8)] - s.slot[ml.idx], axis=1)
    np.testing.assert_allclose(ml.d, dist)
    edges = st.member_lists(s, neighbour_set="edges")
    assert edges.pot.sum() == 40 * 16 * 2
    single = st.member_lists(s, d_mode="single", d_single=1.5)
    assert np.all(single.d == 1.5)


def test_place_group_into_reserved_block():
    s = st.paper_structure()
    s2 = st.place_group(s, 1, 1)
    assert s2.n_uav == 369 and s2.n_groups == 41
    np.testing.assert_allclose(s2.slot[:360], s.slot)
    new = s2.slot[360:]
    assert new[:, 0].min() == 0 and new[:, 1].min() == 0  # block B_11 at q^r
    assert (1, 1) not in st.reserved_blocks(s2)
    with pytest.raises(ValueError, match="not a free reserved block"):
        st.place_group(s2, 1, 1)
    with pytest.raises(ValueError):
        st.place_group(s, 1, 2)  # occupied


def test_middle_groups_are_central_and_deterministic():
    s = st.paper_structure()
    mid = st.middle_groups(s, 4)
    assert len(mid) == 4 and list(mid) == list(st.middle_groups(s, 4))
    centres = np.array([s.slot[s.group == g].mean(axis=0) for g in range(40)])
    d = np.linalg.norm(centres - s.centre, axis=1)
    assert d[mid].max() <= np.sort(d)[3] + 1e-9


def test_scaled_structure_counts():
    for f in (1, 2):
        s = st.scaled_structure(f)
        assert s.n_uav == 360 * f * f
