"""Packet loss per link from MAVLink sequence gaps (sans-I/O, no clock of its own).

Every MAVLink link numbers its packets 0..255 and wraps (the simulated autopilots keep one counter per
(aircraft, peer) pair, as an ArduPilot channel does). A receiver that sees ``seq`` after ``last`` has
missed ``(seq - last - 1) mod 256`` packets; a gap of 128 or more is taken for a packet that arrived
late or twice: it is neither counted as a loss nor taken as the new ``last``. A link that
reconnects starts afresh (:meth:`LinkLoss.reset`), so the jump of its counter is not a loss.

:class:`LinkLoss` keeps, per link: the totals since the start; the counts since the last
:meth:`LinkLoss.take` (the station takes them every frame for its per-group moving average); and the
counts of the current judging window (:meth:`LinkLoss.judge`), which marks a link degraded when at
least ``degraded`` of its packets in the window were lost and ok again below ``recovered`` -- the
hysteresis keeps a link near the threshold from flapping.

:class:`ArrayLinkLoss` is the same accounting with its per-link state in numpy arrays, so that compiled code can
note the packets of many links in one call (the ground station, one batch of datagrams from every vehicle at a time);
:class:`LinkLoss` keeps Python lists, cheaper for one packet at a time from Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LinkLoss", "ArrayLinkLoss", "LinkChange", "sequence_gap"]


def sequence_gap(last: int, seq: int) -> int:
    """Packets missed between ``last`` and ``seq`` (0..255 each), or -1 when ``seq`` is late or repeated
    (a gap of 128 or more: neither a loss nor the new last)."""
    gap = (seq - last - 1) & 0xFF
    return gap if gap < 128 else -1


@dataclass(frozen=True)
class LinkChange:
    """A link became degraded (``degraded`` True) or ok again, judged over one window.

    Attributes:
        link: link index.
        degraded: the new state.
        lost: packets lost in the window.
        total: packets sent in the window (received + lost).
    """

    link: int
    degraded: bool
    lost: int
    total: int

    @property
    def fraction(self) -> float:
        """lost / total in the window."""
        return self.lost / self.total if self.total else 0.0


class LinkLoss:
    """Sequence-gap loss on ``n`` links.

    Args:
        n: number of links.
        degraded: a window with at least this share lost marks the link degraded (0..1).
        recovered: a degraded link is ok again after a window with less than this share lost.
        min_packets: windows with fewer packets (received + lost) are not judged.

    Attributes:
        received: [n] packets received since the start.
        lost: [n] packets lost since the start (by sequence gaps).
        is_degraded: [n] the state given by the last judgement.
    """

    def __init__(self, n: int, *, degraded: float = 0.2, recovered: float = 0.1, min_packets: int = 10) -> None:
        if not 0.0 < recovered <= degraded <= 1.0:
            raise ValueError(f"need 0 < recovered <= degraded <= 1, got recovered {recovered}, degraded {degraded}")
        self.n = n
        self.degraded = degraded
        self.recovered = recovered
        self.min_packets = min_packets
        self._last = [-1] * n
        self.received = np.zeros(n, dtype=np.int64)
        self.lost = np.zeros(n, dtype=np.int64)
        self._t_recv = [0] * n
        self._t_lost = [0] * n
        self._w_recv = np.zeros(n, dtype=np.int64)
        self._w_lost = np.zeros(n, dtype=np.int64)
        self.is_degraded = np.zeros(n, dtype=bool)

    def note(self, link: int, seq: int) -> None:
        """A packet numbered ``seq`` (0..255) arrived on ``link``."""
        prev = self._last[link]
        self._t_recv[link] += 1
        if prev < 0:
            self._last[link] = seq
            return
        gap = sequence_gap(prev, seq)
        if gap >= 0:
            self._t_lost[link] += gap
            self._last[link] = seq

    def note_frames(self, link: int, packed: list[int], sysid: int) -> None:
        """The frames of :func:`protocol.fastpath.scan_traffic_datagram`'s ``seqs`` (``seq | sysid << 8 | compid
        << 16`` each) that come from component 1 of ``sysid`` (an autopilot) arrived on ``link``."""
        own = (sysid << 8) | (1 << 16)
        for v in packed:
            if v & ~0xFF == own:
                self.note(link, v & 0xFF)

    def reset(self, link: int) -> None:
        """``link`` reconnected: its next packet starts a new count (no gap is taken from it)."""
        self._last[link] = -1

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """Packets received and lost per link since the last call ([n] int64 each); adds them to the totals
        and to the judging window."""
        recv = np.asarray(self._t_recv, dtype=np.int64)
        lost = np.asarray(self._t_lost, dtype=np.int64)
        self._t_recv = [0] * self.n
        self._t_lost = [0] * self.n
        self.received += recv
        self.lost += lost
        self._w_recv += recv
        self._w_lost += lost
        return recv, lost

    def judge(self, skip: np.ndarray | None = None) -> list[LinkChange]:
        """End the judging window (call :meth:`take` first): the links whose state changed.

        Args:
            skip: [n] bool, links not judged (e.g. vehicles known lost); their window is dropped too.
        """
        total = self._w_recv + self._w_lost
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(total > 0, self._w_lost / np.maximum(total, 1), 0.0)
        judged = total >= self.min_packets
        if skip is not None:
            judged &= ~skip
        bad = judged & ~self.is_degraded & (frac >= self.degraded)
        good = judged & self.is_degraded & (frac < self.recovered)
        out = [LinkChange(int(i), True, int(self._w_lost[i]), int(total[i])) for i in np.flatnonzero(bad)]
        out += [LinkChange(int(i), False, int(self._w_lost[i]), int(total[i])) for i in np.flatnonzero(good)]
        out.sort(key=lambda c: c.link)
        self.is_degraded[bad] = True
        self.is_degraded[good] = False
        self._w_recv[:] = 0
        self._w_lost[:] = 0
        return out

    def totals(self) -> tuple[int, int]:
        """Packets received and lost on every link since the start (including those not taken yet)."""
        return int(self.received.sum()) + sum(self._t_recv), int(self.lost.sum()) + sum(self._t_lost)

    def restart_window(self) -> None:
        """Start the judging window now (what came before is in the totals but judged in no window)."""
        self.take()
        self._w_recv[:] = 0
        self._w_lost[:] = 0

    @property
    def fraction(self) -> float:
        """Share lost of every packet sent on every link since the start (0 before any)."""
        recv, lost = self.totals()
        return lost / (recv + lost) if recv + lost else 0.0


class ArrayLinkLoss(LinkLoss):
    """:class:`LinkLoss` with its per-link state in numpy arrays (module docstring): compiled code that notes
    packets itself (:mod:`gcs.station.rxbatch`) updates :attr:`seq_last`, :attr:`recv_pending` and
    :attr:`lost_pending` exactly as :meth:`note` does, and any mix of the two counts as :meth:`note` alone would.

    Attributes:
        seq_last: [n] int64, the last sequence number taken on each link (-1: none since the start or a reset).
        recv_pending: [n] int64, packets received since the last :meth:`take`.
        lost_pending: [n] int64, packets lost since the last :meth:`take`.
    """

    def __init__(self, n: int, *, degraded: float = 0.2, recovered: float = 0.1, min_packets: int = 10) -> None:
        super().__init__(n, degraded=degraded, recovered=recovered, min_packets=min_packets)
        self.seq_last = np.full(n, -1, dtype=np.int64)
        self.recv_pending = np.zeros(n, dtype=np.int64)
        self.lost_pending = np.zeros(n, dtype=np.int64)

    def note(self, link: int, seq: int) -> None:
        """As :meth:`LinkLoss.note`."""
        prev = int(self.seq_last[link])
        self.recv_pending[link] += 1
        if prev < 0:
            self.seq_last[link] = seq
            return
        gap = sequence_gap(prev, seq)
        if gap >= 0:
            self.lost_pending[link] += gap
            self.seq_last[link] = seq

    def reset(self, link: int) -> None:
        """As :meth:`LinkLoss.reset`."""
        self.seq_last[link] = -1

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`LinkLoss.take`."""
        recv, lost = self.recv_pending.copy(), self.lost_pending.copy()
        self.recv_pending[:] = 0  # (in place: compiled callers hold these arrays)
        self.lost_pending[:] = 0
        self.received += recv
        self.lost += lost
        self._w_recv += recv
        self._w_lost += lost
        return recv, lost

    def totals(self) -> tuple[int, int]:
        """As :meth:`LinkLoss.totals`."""
        return (int(self.received.sum() + self.recv_pending.sum()),
                int(self.lost.sum() + self.lost_pending.sum()))
