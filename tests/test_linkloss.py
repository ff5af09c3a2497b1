"""Packet loss from sequence gaps: the counter (:mod:`protocol.linkloss`) and the ground station's use of it
(per-group loss, ``link_degraded`` / ``link_ok`` events), sans-I/O."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.dashboard.render import event_line
from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from protocol.dialects import fwswarm as fwd
from protocol.linkloss import LinkLoss

MINI = Path(__file__).parent / "mavlink" / "mini.yaml"


def _feed(ll: LinkLoss, link: int, seqs: list[int]) -> None:
    for s in seqs:
        ll.note(link, s & 0xFF)


def test_gaps_count_as_lost_across_the_wrap() -> None:
    ll = LinkLoss(2)
    sent = list(range(250, 250 + 300))  # wraps past 255 once
    kept = [s for k, s in enumerate(sent) if k % 7 != 3]
    _feed(ll, 0, kept)
    _feed(ll, 1, sent)
    recv, lost = ll.take()
    assert recv.tolist() == [len(kept), 300]
    assert lost.tolist() == [300 - len(kept), 0]
    assert ll.fraction == pytest.approx((300 - len(kept)) / 600)


def test_reordered_or_repeated_packets_are_not_losses() -> None:
    ll = LinkLoss(1)
    _feed(ll, 0, [10, 11, 13, 12, 14, 14, 15])  # 12 late (13 made a gap of 1), 14 twice
    _, lost = ll.take()
    assert lost.tolist() == [1]


def test_a_reconnected_link_starts_afresh() -> None:
    ll = LinkLoss(1)
    _feed(ll, 0, [1, 2, 3])
    ll.reset(0)
    _feed(ll, 0, [200, 201])  # a new connection numbers from wherever the autopilot's counter is
    _, lost = ll.take()
    assert lost.tolist() == [0]


def test_judging_has_hysteresis_and_a_minimum_window() -> None:
    ll = LinkLoss(2, degraded=0.2, recovered=0.1, min_packets=10)

    def window(link: int, n: int, lost_every: int | None) -> None:
        seqs = [k for k in range(n) if lost_every is None or k % lost_every]
        start = ll._last[link] + 1 if ll._last[link] >= 0 else 0
        _feed(ll, link, [start + s for s in seqs] + [start + n])
        ll.take()

    window(0, 40, 4)  # 25 % lost: degraded
    window(1, 5, 2)  # too few packets to judge
    ch = ll.judge()
    assert [(c.link, c.degraded, c.lost, c.total) for c in ch] == [(0, True, 9, 40)]  # (seq 0 was never seen)
    window(0, 40, 7)  # ~14 %: between the thresholds, stays degraded
    assert ll.judge() == [] and ll.is_degraded[0]
    window(0, 40, None)  # clean: ok again
    (c,) = ll.judge()
    assert (c.link, c.degraded, c.lost) == (0, False, 0)
    window(0, 40, 4)
    assert ll.judge(skip=np.array([True, False])) == []  # a skipped link is not judged


def test_bad_thresholds_are_refused() -> None:
    with pytest.raises(ValueError, match="recovered <= degraded"):
        LinkLoss(1, degraded=0.1, recovered=0.2)


def test_station_reports_a_lossy_vehicle_link_and_its_recovery() -> None:
    """Vehicle 3's link loses every third packet for 4 s, then nothing: ``link_degraded`` at the end of the
    first 2 s window, ``link_ok`` after the first clean one; the group's loss rises and falls; no other
    vehicle or group is affected."""
    m = load_mission(MINI)
    rate = 20.0
    st = GroundStation(m, StationConfig(rate=rate, lockstep=True))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    victim = 3
    seq = np.zeros(st.n, dtype=np.int64)
    peak = 0.0
    for f in range(int(10 * rate)):
        ms = st.frame_ms(f)
        for i in range(st.n):
            lossy = i == victim and f < 4 * rate
            if not (lossy and f % 3 == 0):
                st.note_vehicle_seq(i, int(seq[i]) & 0xFF)
            seq[i] += 1
            x, y = st.slot[i] + 0.4 * f / rate
            st.on_vehicle_position(i, ms, float(y), float(x), 0.4, 0.4)  # NED
        st.close_frame(f, 100.0 + f / rate)
        if f == int(4 * rate) - 1:
            peak = float(st.link_loss[st.group[victim]])
    ev = [(e.kind, e.who, e.t) for e in st.events if e.kind.startswith("link")]
    assert ev == [("link_degraded", victim, 1.95), ("link_ok", victim, 5.95)], ev
    g = int(st.group[victim])
    assert 0.02 < peak < 0.05  # one link in 9 losing a third: ~3.7 % of the group's packets
    assert st.link_loss[g] < peak / 2 and np.all(np.delete(st.link_loss, g) == 0.0)
    assert int(st.vlink.lost[victim]) == len([f for f in range(1, int(4 * rate)) if f % 3 == 0])
    assert int(np.delete(st.vlink.lost, victim).sum()) == 0
    d = next(e.detail for e in st.events if e.kind == "link_degraded")
    # the window runs from the first closed frame: frames 1..39, drops at 3, 6, .., 39 (the one at 39 shows
    # with the packet of frame 40, in the next window)
    assert d == "sequence gaps: 12 of 38 packets lost in the last 2 s"
    # an aircraft's link: the event names the aircraft, not the group with its number
    line = event_line(next(e for e in st.events if e.kind == "link_degraded"))
    assert f"aircraft {victim}" in line and "group" not in line, line


def test_controller_heartbeat_age_is_never_negative() -> None:
    """A controller's status that already answers a frame the station has not closed (it is ahead by one frame
    in real time) gives an age of 0, not -0.1 s; one that lags gives its lag."""
    from protocol.dialects import fwswarm as fwd

    m = load_mission(MINI)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False))

    def status(ms: int) -> object:
        return fwd.MAVLink_fwswarm_group_status_message(ms, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    st.close_frame(4, 0.0)  # frame 4 closed: 400 ms
    st.on_controller_message(0, status(500), ("127.0.0.1", 1), 0.0)
    assert st.group_statuses()[0].controller_age == 0.0
    st.close_frame(8, 0.1)
    assert st.group_statuses()[0].controller_age == pytest.approx(0.3)


def test_silence_loses_an_aircraft_and_its_telemetry_brings_it_back_but_a_stalled_station_loses_nobody() -> None:
    """Real time, 10 Hz, ``lost_after`` 1 s. Vehicle 3 is silent for 2 s: lost ("no telemetry for 1 s", a loss
    of the run), then it reports again over a lossy link (every third report lost) and once it has reported 5 frames
    (half of 1 s) it is back (``vehicle_back``; the loss is dropped from the run's losses: its link failed, not the
    aircraft). Vehicle 4 reports zero ground speed (down): lost
    for good although it keeps reporting. Then the station stalls for 4 s (it reads nothing, then 40 frames
    late, every report but vehicle 5's): it skips the frames that went by and loses nobody for its own stall."""
    from gcs.dashboard.status import AIRCRAFT_LOST, AIRCRAFT_OK

    m = load_mission(MINI)
    rate = 10.0
    st = GroundStation(m, StationConfig(rate=rate, lockstep=False, frame_timeout=0.05))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)

    def report(f: int, skip: tuple[int, ...] = ()) -> None:
        for i in range(st.n):
            if i in skip:
                continue
            x, y = st.slot[i] + 0.4 * f / rate
            v = 0.0 if (i == 4 and f >= 40) else 0.4
            st.on_vehicle_position(i, st.frame_ms(f), float(y), float(x), v, v)  # NED

    for f in range(120):
        report(f, skip=(3,) if 30 <= f < 50 or (f >= 50 and f % 3 == 0) else ())
        st._started_ticks = True  # (as after tick 0: the frames before are closed here by hand)
        st.close_frame(f, 100.0 + f / rate)
        if f == 45:
            assert st.state[3] == AIRCRAFT_LOST and [e["i"] for e in st.lost_events] == [4, 3]
    kinds = [(e.kind, e.who) for e in st.events if e.kind.startswith("vehicle")]
    assert kinds == [("vehicle_lost", 4), ("vehicle_lost", 3), ("vehicle_back", 3)], kinds
    lost3 = next(e for e in st.events if e.kind == "vehicle_lost" and e.who == 3)
    back3 = next(e for e in st.events if e.kind == "vehicle_back")
    assert lost3.detail == "no telemetry for 1 s" and lost3.t == pytest.approx(4.0)  # last report at frame 29
    assert back3.t == pytest.approx(5.6) and "telemetry again" in back3.detail  # 50, 52, 53, 55, 56 reported
    assert st.state[3] == AIRCRAFT_OK and st.state[4] == AIRCRAFT_LOST
    assert [e["i"] for e in st.lost_events] == [4]  # the down one stays a loss
    # the controllers hear of the down one, not of the silent one: the station's own link went quiet, and told
    # "lost", their laws would stop avoiding an aircraft that may still fly
    told = [(int(n.aircraft), int(n.state)) for g in range(st.n_groups) for n in st._notices[g]]
    assert set(told) == {(4, fwd.FWSWARM_AIRCRAFT_LOST)}, told
    # the stall: frames 120..159 went by unread; the reports of frame 160 come in, but for vehicle 5's
    report(160, skip=(5,))
    now = 200.0
    assert st.closable(now) == -1 and st.frames_skipped == 40 and st.closed == 159  # skipped; 5 waited for ...
    assert st.closable(now + 0.1) == 160  # ... for frame_timeout
    st.close_frame(160, now + 0.1)
    report(161)
    assert st.closable(now + 0.2) == 161
    st.close_frame(161, now + 0.2)
    assert [(e.kind, e.who) for e in st.events if e.kind.startswith("vehicle")] == kinds  # nobody lost for it
    assert (st.state[np.arange(st.n) != 4] == AIRCRAFT_OK).all()


def test_arrival_timing_does_not_lose_vehicles_held_at_their_frame_0_but_loses_one_silent_after() -> None:
    """Arrival timing (real time, 10 Hz, ``lost_after`` 1 s): after tick 0 the vehicles' clocks stand still for
    3 s (a simulator holding frame 0 until every controller has answered it re-sends that frame, late or not at
    all on a loaded machine): nobody is lost for it. Once their clocks run, vehicle 3 falls silent for 2 s: lost."""
    from gcs.dashboard.status import AIRCRAFT_LOST

    m = load_mission(MINI)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", frame_timeout=0.05))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    st.ctl_assigned[:] = True

    def report(ms: int, skip: tuple[int, ...] = ()) -> None:
        for i in range(st.n):
            if i not in skip:
                x, y = st.slot[i] + 0.4 * ms / 1000.0
                st.on_vehicle_position(i, ms, float(y), float(x), 0.4, 0.4)  # NED

    def run_until(end: float, now: float, ms: int | None, step_ms: int = 0, skip: tuple[int, ...] = ()) -> float:
        while now < end:
            st.poll(now)
            if ms is not None:
                report(ms, skip)
                ms += step_ms
            while (f := st.closable(now)) >= 0:
                st.close_frame(f, now)
            now = round(now + 0.1, 6)
        return now

    st.poll(100.0)
    report(0)  # the held frame 0, before tick 0
    assert st.first_ticks() != {}
    now = run_until(101.5, 100.0, None)  # 1.5 s of nothing at all ...
    now = run_until(103.0, now, 0)  # ... then the held frame again, every 0.1 s
    assert not [e for e in st.events if e.kind == "vehicle_lost"] and st.frames_skipped == 0
    now = run_until(106.0, now, 100, 100)  # the clocks run
    assert not [e for e in st.events if e.kind == "vehicle_lost"]
    now = run_until(108.0, now, 3100, 100, skip=(3,))
    lost = [(e.kind, e.who, e.detail) for e in st.events if e.kind == "vehicle_lost"]
    assert lost == [("vehicle_lost", 3, "no telemetry for 1 s")] and st.state[3] == AIRCRAFT_LOST
