"""Swarm structure (eqs 2-10, 42): checkerboard blocks, global slot offsets, group topology.

Conventions (``algorithm.md`` 2.1-2.2): block (l, k), 1-based, holds UAVs iff l + k is odd
(B_11 is reserved). A UAV at local (i, j) of block (l, k) has global row
I = n_1 + ... + n_{l-1} + i and column J = m_1 + ... + m_{k-1} + j, and slot offset
o = [(J - 1) dx, (I - 1) dy] (metres, ENU x east / y north) from the virtual reference
point q^r (element (1, 1) of Xi, which lies in the empty block B_11). Members of a block
are numbered row-major, k = (i - 1) m_k + j, which makes (42) a triangulated grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Structure",
    "build_structure",
    "paper_structure",
    "scaled_structure",
    "block_is_occupied",
    "block_edges",
    "laplacian_42",
    "reserved_blocks",
    "place_group",
    "middle_groups",
    "structure_matrix",
    "member_lists",
    "MemberLists",
]


@dataclass(frozen=True)
class Structure:
    """A formation: N slots in G groups.

    Attributes:
        n_l: block-row heights, shape [a].
        m_k: block-column widths, shape [b].
        dx, dy: slot spacing (m).
        slot: [N, 2] slot offsets o_i from q^r (m, ENU).
        group: [N] group id 0..G-1 (groups ordered by block, row-major over (l, k)).
        local: [N] 0-based row-major member index inside the block.
        row, col: [N] 1-based global row I and column J.
        block: [G, 2] 1-based (l, k) of each group.
        block_shape: [G, 2] (n_l, m_k) of each group.
    """

    n_l: tuple[int, ...]
    m_k: tuple[int, ...]
    dx: float
    dy: float
    slot: np.ndarray
    group: np.ndarray
    local: np.ndarray
    row: np.ndarray
    col: np.ndarray
    block: np.ndarray
    block_shape: np.ndarray

    @property
    def n_uav(self) -> int:
        """Number of UAVs N."""
        return int(self.slot.shape[0])

    @property
    def n_groups(self) -> int:
        """Number of groups G."""
        return int(self.block.shape[0])

    @property
    def extent(self) -> tuple[float, float]:
        """Width (x) and height (y) of the slot bounding box (m)."""
        return (float(np.ptp(self.slot[:, 0])), float(np.ptp(self.slot[:, 1])))

    @property
    def centre(self) -> np.ndarray:
        """Centre [2] of the slot bounding box, relative to q^r (m)."""
        return 0.5 * (self.slot.min(axis=0) + self.slot.max(axis=0))


def block_is_occupied(l: int, k: int) -> bool:
    """Eq (4): block (l, k) (1-based) holds UAVs iff l + k is odd."""
    return (l + k) % 2 == 1


def _validate_blocks(n_l: tuple[int, ...], m_k: tuple[int, ...]) -> None:
    if len(n_l) == 0 or len(m_k) == 0:
        raise ValueError("structure needs at least one block row and one block column")
    if len(n_l) % 2 or len(m_k) % 2:
        raise ValueError(f"eq (4) needs an even number of block rows and columns, got a={len(n_l)}, b={len(m_k)}")
    if min(n_l) < 1 or min(m_k) < 1:
        raise ValueError(f"block sizes must be >= 1, got n_l={n_l}, m_k={m_k}")


def build_structure(
    n_l: tuple[int, ...] | list[int],
    m_k: tuple[int, ...] | list[int],
    dx: float,
    dy: float,
    extra_blocks: tuple[tuple[int, int], ...] = (),
) -> Structure:
    """Build the slot layout of an a x b block structure.

    Args:
        n_l: heights of the a block rows.
        m_k: widths of the b block columns.
        dx, dy: slot spacing (m).
        extra_blocks: 1-based reserved blocks (l, k) that additionally hold a group
            (spare groups placed into reserved space, see :func:`place_group`).

    Returns:
        The :class:`Structure`.

    Raises:
        ValueError: for odd a or b, empty blocks, or an extra block that is not reserved.
    """
    n_l = tuple(int(v) for v in n_l)
    m_k = tuple(int(v) for v in m_k)
    _validate_blocks(n_l, m_k)
    if not (dx > 0 and dy > 0):
        raise ValueError(f"slot spacing must be positive, got dx={dx}, dy={dy}")
    row0 = np.concatenate([[0], np.cumsum(n_l)])
    col0 = np.concatenate([[0], np.cumsum(m_k)])
    blocks = [(l, k) for l in range(1, len(n_l) + 1) for k in range(1, len(m_k) + 1) if block_is_occupied(l, k)]
    for l, k in extra_blocks:
        if not (1 <= l <= len(n_l) and 1 <= k <= len(m_k)):
            raise ValueError(f"block ({l}, {k}) is outside the {len(n_l)} x {len(m_k)} structure")
        if block_is_occupied(l, k) or (l, k) in blocks:
            raise ValueError(f"block ({l}, {k}) is not a free reserved block")
        blocks.append((l, k))
    slot, group, local, rows, cols, shapes = [], [], [], [], [], []
    for g, (l, k) in enumerate(blocks):
        nl, mk = n_l[l - 1], m_k[k - 1]
        shapes.append((nl, mk))
        for i in range(1, nl + 1):
            for j in range(1, mk + 1):
                big_i = row0[l - 1] + i
                big_j = col0[k - 1] + j
                rows.append(big_i)
                cols.append(big_j)
                slot.append(((big_j - 1) * dx, (big_i - 1) * dy))
                group.append(g)
                local.append((i - 1) * mk + (j - 1))
    return Structure(
        n_l=n_l,
        m_k=m_k,
        dx=float(dx),
        dy=float(dy),
        slot=np.asarray(slot, dtype=float),
        group=np.asarray(group, dtype=np.int64),
        local=np.asarray(local, dtype=np.int64),
        row=np.asarray(rows, dtype=np.int64),
        col=np.asarray(cols, dtype=np.int64),
        block=np.asarray(blocks, dtype=np.int64).reshape(-1, 2),
        block_shape=np.asarray(shapes, dtype=np.int64).reshape(-1, 2),
    )


def paper_structure(dx: float = 1.5, dy: float = 1.5) -> Structure:
    """The 360-UAV instance: 8 x 10 blocks of 3 x 3, 40 groups (``algorithm.md`` 2.1)."""
    return build_structure((3,) * 8, (3,) * 10, dx, dy)


def scaled_structure(factor: int, dx: float = 1.5, dy: float = 1.5) -> Structure:
    """The paper's structure with ``factor`` times more block rows and columns (N = 360 factor^2)."""
    if factor < 1:
        raise ValueError(f"factor must be >= 1, got {factor}")
    return build_structure((3,) * (8 * factor), (3,) * (10 * factor), dx, dy)


def structure_matrix(s: Structure) -> np.ndarray:
    """The structure matrix Xi as an integer array [n, m, 2] of (J - 1, I - 1) multipliers.

    Entry [I-1, J-1] is xi_IJ with q_IJ - q^r = xi_IJ * (dx, dy); reserved entries are 0.
    """
    n, m = int(sum(s.n_l)), int(sum(s.m_k))
    xi = np.zeros((n, m, 2), dtype=np.int64)
    xi[s.row - 1, s.col - 1, 0] = s.col - 1
    xi[s.row - 1, s.col - 1, 1] = s.row - 1
    return xi


def block_edges(n: int, m: int) -> list[tuple[int, int]]:
    """Edges of topology (42) for an n x m block, 0-based row-major member numbers.

    Horizontal (i, j)-(i, j+1), vertical (i, j)-(i+1, j) and the one diagonal
    (i, j)-(i+1, j+1); for 3 x 3 this is exactly the 16 edges of (42).
    """
    idx = lambda i, j: i * m + j  # noqa: E731
    edges = []
    for i in range(n):
        for j in range(m):
            if j + 1 < m:
                edges.append((idx(i, j), idx(i, j + 1)))
            if i + 1 < n:
                edges.append((idx(i, j), idx(i + 1, j)))
            if i + 1 < n and j + 1 < m:
                edges.append((idx(i, j), idx(i + 1, j + 1)))
    return sorted(edges)


def laplacian_42(n: int = 3, m: int = 3) -> np.ndarray:
    """Graph Laplacian [n m, n m] of topology (42) with a_ij in {0, 1}."""
    k = n * m
    lap = np.zeros((k, k))
    for a, b in block_edges(n, m):
        lap[a, b] = lap[b, a] = -1.0
    lap[np.diag_indices(k)] = -lap.sum(axis=1)
    return lap


def reserved_blocks(s: Structure) -> list[tuple[int, int]]:
    """1-based (l, k) of the reserved blocks that hold no group yet."""
    used = {tuple(b) for b in s.block.tolist()}
    return [
        (l, k)
        for l in range(1, len(s.n_l) + 1)
        for k in range(1, len(s.m_k) + 1)
        if not block_is_occupied(l, k) and (l, k) not in used
    ]


def place_group(s: Structure, l: int, k: int) -> Structure:
    """Return a new structure with one more group in reserved block (l, k).

    Existing UAVs keep their indices and slots; the new members are appended.

    Raises:
        ValueError: if (l, k) is occupied, already used, or outside the structure.
    """
    extra = tuple(tuple(int(v) for v in b) for b in s.block.tolist() if not block_is_occupied(*b))
    return build_structure(s.n_l, s.m_k, s.dx, s.dy, extra_blocks=extra + ((l, k),))  # type: ignore[arg-type]


def middle_groups(s: Structure, count: int) -> np.ndarray:
    """Ids of the ``count`` groups whose slot centres are closest to the formation centre.

    Ties are broken by group id, so the choice is deterministic (scenario c, 2.7).
    """
    centres = np.array([s.slot[s.group == g].mean(axis=0) for g in range(s.n_groups)])
    dist = np.linalg.norm(centres - s.centre, axis=1)
    order = np.lexsort((np.arange(s.n_groups), np.round(dist, 9)))
    return np.sort(order[:count])


@dataclass(frozen=True)
class MemberLists:
    """Per-UAV lists of same-group members in CSR form (static, built at t = 0).

    Attributes:
        ptr: [N + 1] offsets; members of UAV i are idx[ptr[i]:ptr[i + 1]].
        idx: [E] member indices (j != i).
        adj: [E] consensus weight a_ij from (42), 0 or 1.
        pot: [E] 1 where the alpha potential acts (all members, or only edges).
        d: [E] desired Euclidean distance d_ij (m).
    """

    ptr: np.ndarray
    idx: np.ndarray
    adj: np.ndarray
    pot: np.ndarray
    d: np.ndarray


def member_lists(s: Structure, d_mode: str = "pair", d_single: float = 1.5, neighbour_set: str = "all",
                 r_alpha: float = 10.0) -> MemberLists:
    """Build the in-group neighbour lists of (16) and (42).

    Args:
        s: the structure.
        d_mode: "pair" (d_ij = ||o_i - o_j||) or "single" (d_ij = d_single).
        d_single: the single desired distance (m).
        neighbour_set: "all" (potential over N^alpha: members within r_alpha of the
            initial slot) or "edges" (potential only over (42) edges).
        r_alpha: neighbour radius (m) of (16), applied to slot distances.

    Returns:
        :class:`MemberLists`.
    """
    n = s.n_uav
    ptr = np.zeros(n + 1, dtype=np.int64)
    idx: list[int] = []
    adj: list[float] = []
    pot: list[float] = []
    dd: list[float] = []
    edge_sets: dict[tuple[int, int], set[tuple[int, int]]] = {}
    for i in range(n):
        g = int(s.group[i])
        nl, mk = (int(v) for v in s.block_shape[g])
        if (nl, mk) not in edge_sets:
            edge_sets[(nl, mk)] = set(block_edges(nl, mk))
        edges = edge_sets[(nl, mk)]
        members = np.flatnonzero(s.group == g)
        for j in members:
            if j == i:
                continue
            dist = float(np.linalg.norm(s.slot[i] - s.slot[j]))
            a, b = sorted((int(s.local[i]), int(s.local[j])))
            is_edge = (a, b) in edges
            in_na = dist < r_alpha
            if not (in_na or is_edge):
                continue
            idx.append(int(j))
            adj.append(1.0 if is_edge else 0.0)
            pot.append(1.0 if (is_edge if neighbour_set == "edges" else in_na) else 0.0)
            dd.append(dist if d_mode == "pair" else float(d_single))
        ptr[i + 1] = len(idx)
    return MemberLists(
        ptr=ptr,
        idx=np.asarray(idx, dtype=np.int64),
        adj=np.asarray(adj, dtype=float),
        pot=np.asarray(pot, dtype=float),
        d=np.asarray(dd, dtype=float),
    )
