"""Telemetry (sans-I/O): per-peer stream rates, message builders and the batch encoding path.

Theory of operation
-------------------
*Streams.* Every aircraft streams the messages of :data:`STREAMS`. Each (aircraft, peer) pair has its
own rate per stream (:class:`PeerTable`): the aircraft's SR0_* parameter unless the peer asked for
another rate with REQUEST_DATA_STREAM (ArduPilot stream groups) or MAV_CMD_SET_MESSAGE_INTERVAL. With the
``sitl_streams`` behaviour (the ``arduplane-sitl`` profile) the defaults are ArduPlane's instead
(:data:`vehicle_sim.profiles.SITL_STREAMS`: every group at 1 Hz, ArduPilot's own messages included, built by
:mod:`vehicle_sim.sitl_telemetry`); without it those extra streams are never sent.
Scheduling is in whole telemetry frames (integers, so it is deterministic): a stream at ``hz`` is
due every ``max(1, round(rate / hz))`` frames, counted from the frame the pair appeared.

*Encoding.* Unsigned telemetry for many aircraft is built as field arrays and encoded in one call of
:class:`protocol.batch.BatchEncoder` per message type; signed telemetry and single replies go through
per-aircraft :class:`protocol.codec.Encoder` objects (:class:`Transmitter`). A message due for several
peers of one aircraft is encoded once; the copy for each peer is then numbered on that peer's link.

*Sequence numbers.* Each (aircraft, peer) pair is one MAVLink link with its own sequence counter
(:attr:`PeerTable.seq`), as an ArduPilot channel numbers its own packets: a peer sees consecutive
numbers from an aircraft unless packets were lost on the way, so a receiver can count loss per link
from the gaps. :meth:`Transmitter.stamp` writes the numbers into the shared encoding (seq byte and
CRC, :func:`protocol.batch.restamp_frames`; a signed frame is signed again).

*Traffic.* ADSB_VEHICLE rows are (receiver i, heard aircraft j) pairs from :func:`traffic_lists`:
the spatial-hash neighbour search, filtered per receiver by ADSB_LIST_RADIUS, nearest first, at most
ADSB_LIST_MAX, without the receiver's own network unless configured otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mav

from protocol import frames
from protocol._layout import x25_table
from protocol.batch import BatchEncoder, EncodedBatch, restamp_frame, restamp_frames, seq_crc_table
from protocol.codec import Encoder
from protocol.identity import ARDUPLANE_SITL_SW_VERSION, FWSWARM_PRODUCT_ID, FWSWARM_VENDOR_ID
from protocol.signing import SigningConfig, resign_frame
from swarm.neighbors import neighbor_lists

from .autopilot import Fleet, PlaneMode
from .profiles import SITL_MACHINE_ID, SITL_NAV_ONLY, SITL_STREAMS
from .sitl_telemetry import SITL_ONLY, sitl_fields

__all__ = ["STREAMS", "STREAM_PARAM", "DATA_STREAM_GROUPS", "PeerTable", "Transmitter", "build_fields",
           "traffic_lists", "base_mode", "SENSORS"]

#: Streamed messages, in the order they are put into a frame. Traffic (ADSB_VEHICLE) comes before the
#: messages that carry ``time_boot_ms``, so that for a peer the last of those it receives in a frame ends
#: the aircraft's frame: a lockstep controller knows that frame k of aircraft i is complete when i's
#: LOCAL_POSITION_NED (or GLOBAL_POSITION_INT, ATTITUDE, SYSTEM_TIME) of frame k has arrived.
STREAMS: tuple[str, ...] = ("HEARTBEAT", "SYS_STATUS", "ADSB_VEHICLE", "VFR_HUD", "GLOBAL_POSITION_INT",
                            "LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME", *SITL_ONLY)
#: Parameter giving each stream's default rate (Hz); HEARTBEAT is fixed at 1 Hz.
STREAM_PARAM: dict[str, str | None] = {
    "HEARTBEAT": None, "SYS_STATUS": "SR0_EXT_STAT", "GLOBAL_POSITION_INT": "SR0_POSITION",
    "LOCAL_POSITION_NED": "SR0_POSITION", "ATTITUDE": "SR0_EXTRA1", "VFR_HUD": "SR0_EXTRA2",
    "SYSTEM_TIME": "SR0_EXTRA3", "ADSB_VEHICLE": "SR0_ADSB"}
#: MAV_DATA_STREAM id -> streams it sets (ArduPilot's groups, restricted to what we send; 0 = ALL: every group,
#: MAVn_ADSB's too, as ArduPilot's handle_request_data_stream does).
DATA_STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    mav.MAV_DATA_STREAM_ALL: tuple(n for n in STREAMS if n != "HEARTBEAT"),
    **{g: tuple(n for n in STREAMS if SITL_STREAMS.get(n, (-1, 0.0))[0] == g)
       for g in (mav.MAV_DATA_STREAM_RAW_SENSORS, mav.MAV_DATA_STREAM_EXTENDED_STATUS, mav.MAV_DATA_STREAM_RC_CHANNELS,
                 mav.MAV_DATA_STREAM_POSITION, mav.MAV_DATA_STREAM_EXTRA1, mav.MAV_DATA_STREAM_EXTRA2,
                 mav.MAV_DATA_STREAM_EXTRA3)}}
STREAM_INDEX = {name: k for k, name in enumerate(STREAMS)}
#: Message ids of the streams (ArduPilot's own messages from pymavlink's ardupilotmega dialect).
STREAM_MSGID = {name: int(getattr(apm, f"MAVLINK_MSG_ID_{name}")) for name in STREAMS}
_SITL_ONLY_COLS = np.array([STREAM_INDEX[n] for n in SITL_ONLY], dtype=np.int64)
_NAV_ONLY_COLS = np.array([STREAM_INDEX[n] for n in sorted(SITL_NAV_ONLY)], dtype=np.int64)
_SITL_DEFAULT_HZ = np.array([1.0 if n == "HEARTBEAT" else SITL_STREAMS.get(n, (0, math.nan))[1] for n in STREAMS])
"""Default rate of every stream with ``sitl_streams`` (NaN: the SR0_* parameter's, i.e. ADSB_VEHICLE)."""

#: SYS_STATUS sensor bits reported present, enabled and (normally) healthy.
SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | mav.MAV_SYS_STATUS_GEOFENCE | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_PREARM_CHECK)
_UNHEALTHY_WHEN_BROKEN = mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_PREARM_CHECK
_ADSB_FLAGS = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE | mav.ADSB_FLAGS_VALID_HEADING
               | mav.ADSB_FLAGS_VALID_VELOCITY | mav.ADSB_FLAGS_VALID_CALLSIGN | mav.ADSB_FLAGS_SIMULATED)


def base_mode(mode: np.ndarray, armed: np.ndarray) -> np.ndarray:
    """HEARTBEAT base_mode as ArduPlane builds it (best effort; custom_mode is what matters).

    CUSTOM_MODE_ENABLED always; MANUAL -> MANUAL_INPUT; every other mode STABILIZE; AUTO, RTL, LOITER,
    TAKEOFF, GUIDED also GUIDED_ENABLED; SAFETY_ARMED when armed.
    """
    out = np.full(mode.shape, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, dtype=np.int64)
    out |= np.where(mode == PlaneMode.MANUAL, mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
                    mav.MAV_MODE_FLAG_STABILIZE_ENABLED)
    guided = np.isin(mode, (PlaneMode.AUTO, PlaneMode.RTL, PlaneMode.LOITER, PlaneMode.TAKEOFF, PlaneMode.GUIDED))
    out |= np.where(guided, mav.MAV_MODE_FLAG_GUIDED_ENABLED, 0)
    out |= np.where(armed, mav.MAV_MODE_FLAG_SAFETY_ARMED, 0)
    return out


def build_fields(fleet: Fleet, name: str, idx: np.ndarray, time_boot_ms: int) -> dict[str, Any]:
    """Field arrays (MAVLink units) of message ``name`` for the aircraft ``idx``.

    Args:
        fleet: the fleet.
        name: one of the non-traffic :data:`STREAMS`, ``"HOME_POSITION"`` or ``"AUTOPILOT_VERSION"``.
        idx: [K] aircraft indices.
        time_boot_ms: sim time of the frame (ms).

    Returns:
        field name -> array [K] (or scalar).
    """
    if name in SITL_ONLY:
        return sitl_fields(fleet, name, idx, time_boot_ms)
    if fleet.quirks and name not in ("HEARTBEAT", "SYS_STATUS"):
        return _sitl_fields(fleet, name, idx, time_boot_ms)
    return _plain_fields(fleet, name, idx, time_boot_ms)


def _plain_fields(fleet: Fleet, name: str, idx: np.ndarray, time_boot_ms: int) -> dict[str, Any]:
    """:func:`build_fields` of one simulator serving every aircraft in the mission's frame and clock."""
    s = fleet.s
    o = fleet.config.origin
    if name == "HEARTBEAT":
        return {"type": mav.MAV_TYPE_FIXED_WING, "autopilot": mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                "base_mode": base_mode(s.mode[idx], s.armed[idx]), "custom_mode": s.mode[idx],
                "system_status": fleet.mav_state()[idx], "mavlink_version": 3}
    if name == "SYS_STATUS":
        broken = s.failed[idx] | ~s.alive[idx]
        return {"onboard_control_sensors_present": SENSORS, "onboard_control_sensors_enabled": SENSORS,
                "onboard_control_sensors_health": np.where(broken, SENSORS & ~_UNHEALTHY_WHEN_BROKEN, SENSORS),
                "load": 100, "voltage_battery": 12600, "current_battery": -1, "battery_remaining": -1,
                "drop_rate_comm": 0, "errors_comm": 0, "errors_count1": 0, "errors_count2": 0,
                "errors_count3": 0, "errors_count4": 0}
    if name == "SYSTEM_TIME":
        t_us = int(round((fleet.config.unix_time0 + time_boot_ms / 1000.0) * 1e6))
        return {"time_unix_usec": t_us, "time_boot_ms": time_boot_ms}
    if name == "AUTOPILOT_VERSION":
        k = len(idx)
        if fleet.arduplane:  # what the measured SITL ArduPlane reports (protocol.identity)
            sw, vendor, product = ARDUPLANE_SITL_SW_VERSION, 0, 0
            custom = np.tile(np.frombuffer(b"90700977", dtype=np.uint8), (k, 1))
        else:
            sw, vendor, product = (0 << 24) | (1 << 16) | 255, FWSWARM_VENDOR_ID, FWSWARM_PRODUCT_ID
            custom = np.zeros((k, 8), dtype=np.uint8)
        return {"capabilities": autopilot_capabilities(fleet.arduplane), "flight_sw_version": sw,
                "middleware_sw_version": 0, "os_sw_version": 0, "board_version": 0,
                "flight_custom_version": custom,
                "middleware_custom_version": np.zeros((k, 8), dtype=np.uint8),
                "os_custom_version": np.zeros((k, 8), dtype=np.uint8), "vendor_id": vendor,
                "product_id": product, "uid": fleet.ident.icao[idx]}
    if name == "HOME_POSITION":
        lat, lon = frames.enu_to_latlon_e7(s.home[idx], o)
        ned = frames.enu_to_ned(s.home[idx])
        return {"latitude": lat, "longitude": lon, "altitude": frames.metres_to_mm(np.full(len(idx), o.alt0)),
                "x": ned[:, 0], "y": ned[:, 1], "z": 0.0, "q": np.tile([1.0, 0.0, 0.0, 0.0], (len(idx), 1)),
                "approach_x": 0.0, "approach_y": 0.0, "approach_z": 0.0, "time_usec": time_boot_ms * 1000}
    vel_ned = frames.enu_to_ned(fleet.ground_velocity()[idx])
    yaw = frames.heading_to_yaw(s.phi[idx])
    climb = np.clip(s.alt_target[idx] - s.alt[idx], -s.alt_rate[idx], s.alt_rate[idx])
    climb = np.where(np.abs(climb) > 1e-9, np.sign(climb) * s.alt_rate[idx], 0.0)
    if name == "GLOBAL_POSITION_INT":
        lat, lon = frames.enu_to_latlon_e7(s.pos[idx], o)
        return {"time_boot_ms": time_boot_ms, "lat": lat, "lon": lon,
                "alt": frames.metres_to_mm(o.alt0 + s.alt[idx]), "relative_alt": frames.metres_to_mm(s.alt[idx]),
                "vx": frames.velocity_to_cms(vel_ned[:, 0]), "vy": frames.velocity_to_cms(vel_ned[:, 1]),
                "vz": frames.velocity_to_cms(-climb), "hdg": frames.yaw_to_cdeg(yaw)}
    if name == "LOCAL_POSITION_NED":
        ned = frames.enu_to_ned(s.pos[idx])
        return {"time_boot_ms": time_boot_ms, "x": ned[:, 0], "y": ned[:, 1], "z": -s.alt[idx],
                "vx": vel_ned[:, 0], "vy": vel_ned[:, 1], "vz": -climb}
    if name == "ATTITUDE":
        return {"time_boot_ms": time_boot_ms, "roll": fleet.roll()[idx], "pitch": 0.0, "yaw": yaw,
                "rollspeed": 0.0, "pitchspeed": 0.0,
                "yawspeed": frames.heading_rate_to_yaw_rate(s.n_psi[idx])}
    if name == "VFR_HUD":
        lim = fleet.limits_rows()[idx]
        thr = np.clip(np.rint(100.0 * (s.v[idx] - lim[:, 0]) / (lim[:, 1] - lim[:, 0])), 0, 100)
        return {"airspeed": s.v[idx], "groundspeed": np.hypot(vel_ned[:, 0], vel_ned[:, 1]),
                "heading": (frames.yaw_to_cdeg(yaw) // 100).astype(np.int64), "throttle": thr.astype(np.int64),
                "alt": o.alt0 + s.alt[idx], "climb": climb}
    raise ValueError(f"no builder for message {name!r}")


def _sitl_fields(fleet: Fleet, name: str, idx: np.ndarray, time_boot_ms: int) -> dict[str, Any]:
    """:func:`build_fields` with the SITL quirks (:mod:`vehicle_sim.profiles`): each aircraft's own boot clock
    (``time_boot_ms`` + its boot offset; SYSTEM_TIME's Unix time is common), LOCAL_POSITION_NED and
    HOME_POSITION about its own home, VFR_HUD's airspeed in EAS (ground speed / ``tas_ratio``),
    AUTOPILOT_VERSION with ``uid`` 0 and the shared machine id in ``uid2``."""
    q = fleet.quirks
    out = _plain_fields(fleet, name, idx, time_boot_ms)
    if "boot_clock" in q:
        boot = fleet.boot_ms[idx]
        if "time_boot_ms" in out:
            out["time_boot_ms"] = time_boot_ms + boot
        if name == "HOME_POSITION":
            out["time_usec"] = (time_boot_ms + boot) * 1000
    if "own_origin" in q and name == "LOCAL_POSITION_NED":
        ned = frames.enu_to_ned(fleet.s.pos[idx] - fleet.s.home[idx])
        out["x"], out["y"] = ned[:, 0], ned[:, 1]
    elif "own_origin" in q and name == "HOME_POSITION":
        out["x"], out["y"] = 0.0, 0.0
    if name == "VFR_HUD" and fleet.tas_ratio != 1.0:
        out["airspeed"] = fleet.s.v[idx] / fleet.tas_ratio
    if name == "AUTOPILOT_VERSION" and "shared_uid" in q:
        uid2 = np.zeros(18, dtype=np.uint8)
        uid2[:len(SITL_MACHINE_ID)] = np.frombuffer(SITL_MACHINE_ID, dtype=np.uint8)
        out["uid"] = 0
        out["uid2"] = np.tile(uid2, (len(idx), 1))
    return out


def autopilot_capabilities(arduplane: bool = False) -> int:
    """MAV_PROTOCOL_CAPABILITY bits advertised in AUTOPILOT_VERSION: only what the autopilot does.

    MISSION_FLOAT/INT (both item forms), COMMAND_INT, MAVLINK2, MISSION_FENCE (the mission's obstacles,
    exclusion circles), PARAM_ENCODE_C_CAST (float values of integer parameters); the fwswarm profile
    also SET_POSITION_TARGET_LOCAL_NED (its setpoints), which the arduplane profile ignores. Not
    advertised: FTP (NAKed), MISSION_RALLY (stored but never flown), SET_ATTITUDE_TARGET, TERRAIN.
    """
    caps = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    if not arduplane:
        caps |= mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    return int(caps)


@njit(cache=True)
def _filter_traffic(pos: np.ndarray, ptr: np.ndarray, idx: np.ndarray, recv: np.ndarray, radius: np.ndarray,
                    kmax: np.ndarray, network: np.ndarray, include_own: bool, out_ptr: np.ndarray,
                    out_idx: np.ndarray) -> int:
    k = 0
    for r in range(recv.shape[0]):
        i = recv[r]
        out_ptr[r] = k
        r2 = radius[i] * radius[i]
        start = k
        for t in range(ptr[i], ptr[i + 1]):
            j = idx[t]
            if not include_own and network[j] == network[i]:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            d2 = dx * dx + dy * dy
            if d2 >= r2:
                continue
            # insertion into the receiver's list, sorted by distance then index (deterministic)
            pos_ins = k
            while pos_ins > start:
                jj = out_idx[pos_ins - 1]
                ex = pos[jj, 0] - pos[i, 0]
                ey = pos[jj, 1] - pos[i, 1]
                e2 = ex * ex + ey * ey
                if e2 < d2 or (e2 == d2 and jj < j):
                    break
                pos_ins -= 1
            if pos_ins - start >= kmax[i]:
                continue
            end = min(k, start + kmax[i] - 1)
            for q in range(end, pos_ins, -1):
                out_idx[q] = out_idx[q - 1]
            out_idx[pos_ins] = j
            k = end + 1
    out_ptr[recv.shape[0]] = k
    return k


def traffic_lists(fleet: Fleet, recv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Traffic each receiver hears (see the module docstring).

    Args:
        fleet: the fleet.
        recv: [R] receiver aircraft indices.

    Returns:
        ``(ptr [R + 1], heard [E])``: receiver ``recv[r]`` hears ``heard[ptr[r]:ptr[r+1]]``, nearest first.
    """
    recv = np.ascontiguousarray(recv, dtype=np.int64)
    radius = fleet.params.col("ADSB_LIST_RADIUS").copy()
    kmax = fleet.params.col("ADSB_LIST_MAX").astype(np.int64)
    rmax = float(radius[recv].max()) if recv.size else 0.0
    out_ptr = np.zeros(recv.size + 1, dtype=np.int64)
    if rmax <= 0 or fleet.n < 2 or "no_adsb" in fleet.quirks:  # separate SITL instances hear nobody
        return out_ptr, np.zeros(0, dtype=np.int64)
    pos = fleet.s.pos
    ptr = np.zeros(fleet.n + 1, dtype=np.int64)
    nb = np.empty(max(16, 16 * fleet.n), dtype=np.int64)
    alive = fleet.s.alive  # collided aircraft are removed: nobody hears them
    if not fleet.s.airborne.all():  # nor aircraft on the ground (a ground start): traffic is in the air
        alive = alive & fleet.s.airborne
    k = neighbor_lists(pos, alive, rmax, ptr, nb)
    if k < 0:
        nb = np.empty(-k, dtype=np.int64)
        k = neighbor_lists(pos, alive, rmax, ptr, nb)
    cap = int(min(k, int(kmax[recv].sum()) if recv.size else 0)) + 1
    out_idx = np.empty(cap, dtype=np.int64)
    m = _filter_traffic(pos, ptr, nb, recv, radius, kmax, fleet.ident.network,
                        bool(fleet.config.adsb_include_own_network), out_ptr, out_idx)
    return out_ptr, out_idx[:m].copy()


def traffic_fields(fleet: Fleet, heard: np.ndarray) -> dict[str, Any]:
    """ADSB_VEHICLE field arrays describing aircraft ``heard`` [E]."""
    s = fleet.s
    o = fleet.config.origin
    lat, lon = frames.enu_to_latlon_e7(s.pos[heard], o)
    speed = np.hypot(*fleet.ground_velocity()[heard].T) if heard.size else np.zeros(0)
    return {"ICAO_address": fleet.ident.icao[heard], "lat": lat, "lon": lon,
            "altitude_type": mav.ADSB_ALTITUDE_TYPE_GEOMETRIC, "altitude": frames.metres_to_mm(o.alt0 + s.alt[heard]),
            "heading": frames.yaw_to_cdeg(frames.heading_to_yaw(s.phi[heard])),
            "hor_velocity": np.rint(speed * 100.0).astype(np.int64), "ver_velocity": 0,
            "callsign": fleet.callsigns[heard], "emitter_type": mav.ADSB_EMITTER_TYPE_UAV,
            "tslc": 0, "flags": _ADSB_FLAGS, "squawk": 0}


class Transmitter:
    """Encodes outgoing messages (batch or one by one) and numbers them on a link.

    The encodings carry sequence number 0 until :meth:`stamp` / :meth:`stamp_one` gives each copy its
    link's number.

    Args:
        sysid: [N] system ids (component id is 1).
        signing: sign everything with this config (disables the batch path), or ``None``.
    """

    def __init__(self, sysid: np.ndarray, signing: SigningConfig | None = None) -> None:
        self.sysid = np.asarray(sysid, dtype=np.int64)
        self.signing = signing
        self._enc: dict[int, Encoder] = {}
        self._batch: dict[str, BatchEncoder] = {}
        self._dtable = seq_crc_table(x25_table())

    def encoder(self, i: int) -> Encoder:
        """The per-aircraft :class:`protocol.codec.Encoder` (created on first use)."""
        enc = self._enc.get(i)
        if enc is None:
            enc = self._enc[i] = Encoder(int(self.sysid[i]), 1, self.signing)
        return enc

    def encode_one(self, i: int, msg: Any) -> bytes:
        """Encode one pymavlink message from aircraft ``i`` (sequence number 0 until stamped)."""
        enc = self.encoder(i)
        enc.seq = 0
        return enc.encode(msg)

    def encode_rows(self, name: str, fields: dict[str, Any], owner: np.ndarray) -> list[bytes]:
        """Encode one message of type ``name`` per row; row r is sent by aircraft ``owner[r]``.

        Args:
            name: message name.
            fields: field arrays [R] (or scalars).
            owner: [R] sending aircraft.

        Returns:
            R frames (sequence number 0 until stamped).
        """
        return self.encode_batch(name, fields, owner).packets()

    def encode_batch(self, name: str, fields: dict[str, Any], owner: np.ndarray) -> EncodedBatch:
        """Like :meth:`encode_rows`, but return the frames back to back (:class:`EncodedBatch`)."""
        owner = np.asarray(owner, dtype=np.int64)
        r = owner.size
        if r == 0:
            return EncodedBatch(b"", np.zeros(1, dtype=np.int64))
        if self.signing is None:
            be = self._batch.get(name)
            if be is None:
                be = self._batch[name] = BatchEncoder(name)
            return be.encode(fields, sysid=self.sysid[owner], compid=1, seq=0, n=r)
        cls = getattr(mav, f"MAVLink_{name.lower()}_message", None) or getattr(apm, f"MAVLink_{name.lower()}_message")
        cols: dict[str, Any] = {
            k: (v if isinstance(v, list) else np.broadcast_to(np.asarray(v), (r,) + np.shape(v)[1:]))
            for k, v in fields.items()}
        out = []
        for row in range(r):
            kw = {k: (v[row] if isinstance(v, list) else v[row].tolist()) for k, v in cols.items()}
            out.append(self.encode_one(int(owner[row]), cls(**kw)))
        offsets = np.zeros(r + 1, dtype=np.int64)
        np.cumsum([len(b) for b in out], out=offsets[1:])
        return EncodedBatch(b"".join(out), offsets)

    def stamp(self, buffer: np.ndarray, start: np.ndarray, length: np.ndarray, seq: np.ndarray) -> None:
        """Number frames of ``buffer`` in place (seq byte, CRC, and signature when signing).

        Args:
            buffer: uint8 array of whole frames.
            start: [F] byte offset of each frame; length: [F] its length in bytes.
            seq: [F] sequence numbers.
        """
        restamp_frames(buffer, start, seq, self._dtable)
        if self.signing is not None:
            mv = buffer.data  # a writable memoryview of the array
            key = self.signing.secret_key
            for a, n in zip(start.tolist(), length.tolist(), strict=True):
                resign_frame(mv[a:a + n], key)

    def stamp_one(self, frame: bytes, seq: int) -> bytes:
        """A copy of one frame numbered ``seq`` (signed again when signing)."""
        out = restamp_frame(frame, seq, self._dtable)
        if self.signing is not None:
            resign_frame(out, self.signing.secret_key)
        return bytes(out)


class PeerTable:
    """Per-(aircraft, peer) stream rates and schedule (sans-I/O; times are passed in).

    Args:
        n: number of aircraft.
        rate: telemetry frame rate (Hz).
    """

    def __init__(self, n: int, rate: float) -> None:
        self.n = n
        self.rate = rate
        self.rows: dict[tuple[int, Hashable], int] = {}
        self._cap = 0
        m = len(STREAMS)
        self.veh = np.zeros(0, dtype=np.int64)
        self.override = np.zeros((0, m))
        self.next_due = np.zeros((0, m), dtype=np.int64)
        self.last_heard = np.zeros(0)
        self.active = np.zeros(0, dtype=np.bool_)
        self.seq = np.zeros(0, dtype=np.int64)
        """[P] sequence number of the next packet on each pair's link (0..255)."""
        self.peer_id = np.zeros(0, dtype=np.int64)
        """[P] a number per distinct peer address (0, 1, ... in the order they first appeared)."""
        self.peer: list[Hashable] = []
        self._peer_ids: dict[Hashable, int] = {}
        self._rates_version = 0
        """Incremented by every :meth:`set_rate` (the cached intervals of :meth:`due` are then made again)."""
        self._steps_key: tuple[int, int, int, int] | None = None
        self._steps = np.zeros((0, m), dtype=np.int64)

    def _grow(self) -> None:
        new = max(16, 2 * self._cap)
        m = len(STREAMS)

        def ext(a: np.ndarray, fill: Any, shape: tuple[int, ...]) -> np.ndarray:
            b = np.full(shape, fill, dtype=a.dtype)
            b[: a.shape[0]] = a
            return b

        self.veh = ext(self.veh, -1, (new,))
        self.override = ext(self.override, math.nan, (new, m))
        self.next_due = ext(self.next_due, 0, (new, m))
        self.last_heard = ext(self.last_heard, -math.inf, (new,))
        self.active = ext(self.active, False, (new,))
        self.seq = ext(self.seq, 0, (new,))
        self.peer_id = ext(self.peer_id, -1, (new,))
        self._cap = new

    def touch(self, i: int, peer: Hashable, now: float, frame: int) -> tuple[int, bool]:
        """Record traffic from ``peer`` to aircraft ``i``.

        Args:
            i: aircraft index.
            peer: hashable peer address, e.g. ``(host, port)``.
            now: wall-clock time (s), for :meth:`expire`.
            frame: current frame number (a new or revived pair is due for everything now).

        Returns:
            ``(row, is_new)``; ``is_new`` is True for a new or revived pair.
        """
        row = self.rows.get((i, peer))
        new = False
        if row is None:
            row = len(self.peer)
            if row >= self._cap:
                self._grow()
            self.rows[(i, peer)] = row
            self.peer.append(peer)
            self.veh[row] = i
            self.peer_id[row] = self._peer_ids.setdefault(peer, len(self._peer_ids))
            new = True
        if not self.active[row]:
            self.active[row] = True
            self.next_due[row] = frame
            new = True
        self.last_heard[row] = now
        return row, new

    @property
    def n_peer_ids(self) -> int:
        """How many distinct peer addresses :attr:`peer_id` numbers."""
        return len(self._peer_ids)

    def take_seq(self, rows: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Reserve ``counts[k]`` consecutive sequence numbers on link ``rows[k]`` (rows distinct).

        Returns:
            [K] the first number of each reservation (0..255).
        """
        first = self.seq[rows].copy()
        self.seq[rows] = (first + counts) & 0xFF
        return first

    def deactivate(self, i: int, peer: Hashable) -> None:
        """Stop sending to ``peer`` of aircraft ``i`` now (its connection closed); its rates are kept."""
        row = self.rows.get((i, peer))
        if row is not None:
            self.active[row] = False

    def expire(self, now: float, timeout: float) -> list[int]:
        """Deactivate pairs not heard for ``timeout`` seconds; returns their rows."""
        p = len(self.peer)
        dead = np.flatnonzero(self.active[:p] & (now - self.last_heard[:p] > timeout))
        self.active[dead] = False
        return dead.tolist()

    def rows_of(self, i: int) -> list[int]:
        """Active rows of aircraft ``i``."""
        p = len(self.peer)
        return np.flatnonzero(self.active[:p] & (self.veh[:p] == i)).tolist()

    def hz(self, fleet: Fleet, rows: np.ndarray | None = None) -> np.ndarray:
        """[R, M] effective rates (Hz) of the given rows (all rows if None): the peer's override, else the
        default (the SR0_* parameter, or with ``sitl_streams`` ArduPlane's); the SITL-only streams are 0
        without ``sitl_streams``."""
        p = len(self.peer)
        rows = np.arange(p) if rows is None else np.asarray(rows, dtype=np.int64)
        default = np.empty((rows.size, len(STREAMS)))
        veh = self.veh[rows]
        sitl = "sitl_streams" in fleet.quirks
        for k, name in enumerate(STREAMS):
            pname = STREAM_PARAM.get(name)
            if sitl and not math.isnan(_SITL_DEFAULT_HZ[k]):
                default[:, k] = _SITL_DEFAULT_HZ[k]
            elif pname is None:
                default[:, k] = 1.0 if name == "HEARTBEAT" else 0.0
            else:
                default[:, k] = fleet.params.col(pname)[veh]
        ov = self.override[rows]
        out = np.where(np.isnan(ov), default, ov)
        if not sitl:
            out[:, _SITL_ONLY_COLS] = 0.0
        return out

    def set_rate(self, row: int, names: Sequence[str], hz: float | None, frame: int) -> None:
        """Override (``hz`` >= 0; 0 disables) or reset to default (``None``) the rate of streams for a row."""
        self._rates_version += 1
        for name in names:
            k = STREAM_INDEX[name]
            self.override[row, k] = math.nan if hz is None else hz
            if hz is None or hz > 0:
                step = self.interval_frames(hz if hz is not None else 1.0)
                self.next_due[row, k] = min(self.next_due[row, k], frame + step)

    def interval_frames(self, hz: float) -> int:
        """Frames between two messages of a stream at ``hz`` (>= 1)."""
        return max(1, int(round(self.rate / hz))) if hz > 0 else 0

    def _intervals(self, fleet: Fleet) -> np.ndarray:
        """[P, M] frames between two messages of every row's streams (0: off), from :meth:`hz`; made again only when
        a row was added, a rate set or a parameter changed."""
        key = (id(fleet), fleet.params.version, len(self.peer), self._rates_version)
        if key != self._steps_key:
            hz = self.hz(fleet)
            with np.errstate(divide="ignore"):
                self._steps = np.where(hz > 0, np.maximum(1, np.rint(self.rate / np.where(hz > 0, hz, 1.0))),
                                       0).astype(np.int64)
            self._steps_key = key
        return self._steps

    def due(self, fleet: Fleet, frame: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Streams due at ``frame`` and advance their schedule.

        Args:
            fleet: the fleet (for default rates).
            frame: frame number.
            rows: restrict to these rows (e.g. a new peer's catch-up), default all active rows.

        Returns:
            ``(rows [R], due [R, M] bool)``.
        """
        p = len(self.peer)
        rows = np.flatnonzero(self.active[:p]) if rows is None else np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return rows, np.zeros((0, len(STREAMS)), dtype=np.bool_)
        step = self._intervals(fleet)[rows]
        nd = self.next_due[rows]
        due = (step > 0) & (nd <= frame)
        nd[due] = frame + step[due]
        self.next_due[rows] = nd
        if "sitl_streams" in fleet.quirks:  # ArduPlane sends its navigation targets only in a navigating mode
            manual = fleet.s.mode[self.veh[rows]] == PlaneMode.MANUAL
            due[np.ix_(manual, _NAV_ONLY_COLS)] = False
        return rows, due
