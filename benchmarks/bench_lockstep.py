"""Lockstep benchmark: N simulated MAVLink autopilots driven by a trivial controller in another process.

For each N the simulator (this process) runs lockstep with ``wait_controllers=N``; a lean controller
subprocess (one UDP socket) answers every telemetry frame of every aircraft with a
SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_BODY_NED, mask 1479) echoing the frame's ``time_boot_ms``.
After a warm-up the simulator runs a fixed number of sim seconds; reported:

* real-time factor (sim seconds per wall second), ms of wall per frame;
* MAVLink messages per wall second out of the sim and into it (the sim's counters), controller answers;
* CPU seconds of the sim process and of the controller process during the measurement, peak RSS of both;
* the *ratio to beat*: the same traffic (one sim second of the datagrams actually exchanged, recorded
  after the measurement) packed and parsed message by message with plain pymavlink
  (``MAVLink.pack`` / ``parse_buffer``): wall seconds pymavlink alone needs per sim second, split
  into the sim side (encode telemetry + decode setpoints) and the controller side (decode telemetry +
  encode setpoints), and as a fraction of the measured wall time per sim second.

The controller does not check CRCs (trusted loopback) and only walks frame headers up to the first
``time_boot_ms`` (GLOBAL_POSITION_INT / LOCAL_POSITION_NED / ATTITUDE / SYSTEM_TIME) of each datagram.

Example::

    python benchmarks/bench_lockstep.py --counts 360 --sim-seconds 20
    python benchmarks/bench_lockstep.py --counts 360,1440,5760 --sim-seconds 10
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import resource
import select
import socket
import struct
import subprocess
import sys
import time
from typing import Any

_SP_FMT = struct.Struct("<IfffffffffffHBBB")  # SET_POSITION_TARGET_LOCAL_NED wire order
_SP_MSGID = 84
_SP_CRC_EXTRA = 143
_PER_SOCKET = 720  # aircraft per controller socket
_TIME_OFFSET = {33: 0, 32: 0, 30: 0, 2: 8}  # msgid -> offset of time_boot_ms in the payload


# ---------------------------------------------------------------------------------------------- controller
def _controller_main() -> int:
    """Controller subprocess: reads the aircraft ports (JSON list) from stdin, then commands
    ``mark`` / ``stop`` (each answered with one JSON line of counters on stdout)."""
    from fastcrc import crc16

    ports = json.loads(sys.stdin.readline())
    # one socket per _PER_SOCKET aircraft (like one socket per group controller): a lockstep frame is a
    # burst of one datagram per aircraft, and one socket's receive buffer (rmem_max) holds ~4 MiB
    socks = []
    for _ in range(0, len(ports), _PER_SOCKET):
        sk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sk.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        sk.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        sk.bind(("127.0.0.1", 0))
        sk.setblocking(False)
        socks.append(sk)
    addrs = [("127.0.0.1", int(p)) for p in ports]
    index = {a: k for k, a in enumerate(addrs)}
    last = [-1] * len(addrs)
    seqbox = [0]
    hb = bytes.fromhex("fd09000000fabf000000") + bytes([0, 0, 0, 0, 18, 8, 0, 0, 3])  # HEARTBEAT payload
    hb += struct.pack("<H", crc16.mcrf4xx(bytes([50]), crc16.mcrf4xx(hb[1:], 0xFFFF)))
    counters = {"rx_datagrams": 0, "tx_msgs": 0}
    pad = bytes(64)
    sp_pack = _SP_FMT.pack
    mcrf = crc16.mcrf4xx
    extra = bytes([_SP_CRC_EXTRA])
    def heartbeats() -> None:
        for k, a in enumerate(addrs):
            socks[k // _PER_SOCKET].sendto(hb, a)

    heartbeats()
    last_hb = time.monotonic()
    stdin = sys.stdin.fileno()

    def report() -> None:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        out = dict(counters, cpu=ru.ru_utime + ru.ru_stime, maxrss_kb=ru.ru_maxrss)
        sys.stdout.write(json.dumps(out) + "\n")
        sys.stdout.flush()

    while True:
        r, _, _ = select.select([*socks, stdin], [], [], 0.5)
        now = time.monotonic()
        if now - last_hb > 1.0:
            heartbeats()
            last_hb = now
        if stdin in r:
            cmd = sys.stdin.readline().strip()
            report()
            if cmd in ("stop", ""):
                return 0
        for sock in r:
            if sock is not stdin:
                _answer(sock, counters, index, last, addrs, pad, sp_pack, mcrf, extra, seqbox)


def _answer(sock: socket.socket, counters: dict[str, int], index: dict[Any, int], last: list[int],
            addrs: list[tuple[str, int]], pad: bytes, sp_pack: Any, mcrf: Any, extra: bytes, seqbox: list[int]) -> None:
    """Drain one controller socket, answering each aircraft's frame once."""
    recv = sock.recvfrom
    sendto = sock.sendto
    seq = seqbox[0]
    try:
        while True:
            try:
                d, addr = recv(65535)
            except BlockingIOError:
                break
            counters["rx_datagrams"] += 1
            k = index.get(addr)
            if k is None:
                continue
            pos, n, tb = 0, len(d), -1
            while pos + 12 <= n and d[pos] == 0xFD:  # walk the frames up to the first time_boot_ms
                plen = d[pos + 1]
                off = _TIME_OFFSET.get(d[pos + 7] | (d[pos + 8] << 8) | (d[pos + 9] << 16))
                if off is not None:
                    p = d[pos + 10 : pos + 10 + plen] + pad
                    tb = int.from_bytes(p[off : off + 4], "little")
                    break
                pos += plen + 12 + (13 if d[pos + 2] & 1 else 0)
            if tb > last[k]:
                last[k] = tb
                payload = sp_pack(tb, 0.0, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1479, d[5], 1, 8)
                plen = len(payload.rstrip(b"\x00")) or 1
                hdr = bytes((0xFD, plen, 0, 0, seq, 250, 191, _SP_MSGID, 0, 0))
                seq = (seq + 1) & 0xFF
                body = hdr + payload[:plen]
                crc = mcrf(extra, mcrf(body[1:], 0xFFFF))
                sendto(body + struct.pack("<H", crc), addrs[k])
                counters["tx_msgs"] += 1
    finally:
        seqbox[0] = seq


class _Controller:
    def __init__(self, ports: list[int]) -> None:
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--_controller"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self._cmd(json.dumps(ports), reply=False)

    def _cmd(self, line: str, reply: bool = True) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline()) if reply else {}

    def mark(self) -> dict[str, Any]:
        return self._cmd("mark")

    def stop(self) -> dict[str, Any]:
        try:
            out = self._cmd("stop")
        finally:
            self.proc.wait(timeout=10)
        return out


# ---------------------------------------------------------------------------------------------- helpers
def _reset_peak_rss() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _peak_rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _pymavlink_cost(out_dgrams: list[tuple[int, bytes]], in_dgrams: list[bytes], repeats: int = 2) -> dict[str, float]:
    """Seconds plain pymavlink needs to pack and parse the recorded traffic (best of ``repeats``)."""
    from pymavlink.dialects.v20 import common as mav

    def parse(dgrams: list[bytes]) -> tuple[float, list[Any]]:
        best, msgs = float("inf"), []
        for _ in range(repeats):
            p = mav.MAVLink(None)
            p.robust_parsing = True
            t0 = time.perf_counter()
            got: list[Any] = []
            for d in dgrams:
                got.extend(p.parse_buffer(d) or ())
            best = min(best, time.perf_counter() - t0)
            msgs = got
        return best, msgs

    def pack(msgs: list[Any]) -> float:
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            for m in msgs:
                enc.srcSystem = m.get_srcSystem()
                m.pack(enc)
            best = min(best, time.perf_counter() - t0)
        return best

    t_dec_out, out_msgs = parse([d for _, d in out_dgrams])
    t_dec_in, in_msgs = parse(in_dgrams)
    t_enc_out = pack(out_msgs)
    t_enc_in = pack(in_msgs)
    return {"enc_out": t_enc_out, "dec_out": t_dec_out, "enc_in": t_enc_in, "dec_in": t_dec_in,
            "n_out": len(out_msgs), "n_in": len(in_msgs)}


# ---------------------------------------------------------------------------------------------- one run
def run_one(n: int, sim_seconds: float, warmup: float, baseline: bool, profile: str | None,
            networks: str = "9") -> dict[str, Any]:
    import numpy as np

    from vehicle_sim.config import SimConfig
    from vehicle_sim.server import VehicleSim

    # groups of 9 (one MAVLink network each, as in the paper), 2 m grid, parallel headings (the echo
    # controller flies straight at 0.6 m/s, so nobody collides and every setpoint is accepted; the grid keeps
    # ~8 neighbours of each aircraft in ADS-B range, given explicitly: the simulator's default layout is sparser)
    side = int(np.ceil(np.sqrt(n)))
    grid = 2.0 * np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1).reshape(-1, 2)[:n]
    sim = VehicleSim(SimConfig(count=n, base_port=0, networks=networks, wait_controllers=n, lockstep_timeout=5.0,
                               start_timeout=60.0, peer_timeout=30.0, initial_pos=grid.astype(float),
                               initial_phi=np.zeros(n)))
    sim.open()
    ctl = _Controller(sim.ports)
    try:
        sim.run_for(warmup)
        _reset_peak_rss()
        c0 = ctl.mark()
        s0 = sim.stats()
        cpu0, w0 = _cpu(), time.perf_counter()
        f0 = sim.core.frame
        if profile:
            import cProfile
            prof = cProfile.Profile()
            prof.enable()
        sim.run_for(sim_seconds)
        if profile:
            prof.disable()
            prof.dump_stats(profile)
        w1, cpu1 = time.perf_counter(), _cpu()
        frames = sim.core.frame - f0
        s1 = sim.stats()
        c1 = ctl.mark()
        rss = _peak_rss_mb()
        res: dict[str, Any] = {
            "n": n, "frames": frames, "sim_s": frames / sim.config.rate, "wall_s": w1 - w0,
            "rtf": frames / sim.config.rate / (w1 - w0), "ms_per_frame": (w1 - w0) / frames * 1e3,
            "msgs_out_per_s": (s1.get("messages_out", 0) - s0.get("messages_out", 0)) / (w1 - w0),
            "ctl_answers_per_s": (c1["tx_msgs"] - c0["tx_msgs"]) / (w1 - w0),
            "msgs_in_per_s": (s1["ok"] - s0["ok"]) / (w1 - w0),
            "dgrams_out_per_s": (s1["datagrams_out"] - s0["datagrams_out"]) / (w1 - w0),
            "dgrams_in_per_s": (s1["datagrams_in"] - s0["datagrams_in"]) / (w1 - w0),
            "sim_cpu_s": cpu1 - cpu0, "ctl_cpu_s": c1["cpu"] - c0["cpu"], "sim_rss_mb": rss,
            "silenced": s1["controllers_silenced"], "bad": s1["bad_crc"] + s1["truncated"] + s1["garbage_bytes"],
        }
        if baseline:
            out_rec: list[tuple[int, bytes]] = []
            in_rec: list[bytes] = []
            orig_send, orig_poll = sim._send, sim._poll

            def rec_send(i: int, data: bytes, addr: Any) -> None:
                out_rec.append((i, data))
                orig_send(i, data, addr)

            def rec_poll(timeout: float) -> list[tuple[int, bytes, Any]]:
                got = orig_poll(timeout)
                in_rec.extend(d for _, d, _ in got)
                return got

            sim._send = rec_send  # type: ignore[method-assign]
            sim._poll = rec_poll  # type: ignore[method-assign]
            sim.run_for(1.0)
            sim._send, sim._poll = orig_send, orig_poll  # type: ignore[method-assign]
            cost = _pymavlink_cost(out_rec, in_rec)
            res["pymavlink"] = cost
            res["pm_sim_side_s"] = cost["enc_out"] + cost["dec_in"]
            res["pm_ctl_side_s"] = cost["dec_out"] + cost["enc_in"]
            res["pm_msgs_per_sim_s"] = cost["n_out"] + cost["n_in"]
        cs = ctl.stop()
        res["ctl_rss_mb"] = cs["maxrss_kb"] / 1024
        return res
    finally:
        if ctl.proc.poll() is None:
            ctl.proc.kill()
        sim.close()


def _machine() -> str:
    model = ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")), "")
    except (OSError, subprocess.SubprocessError):
        pass
    import numpy
    import pymavlink
    load = os.getloadavg()
    return (f"nproc {os.cpu_count()}, {model}, Python {platform.python_version()}, numpy {numpy.__version__}, "
            f"pymavlink {getattr(pymavlink, '__version__', '?')}, load avg {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--counts", default="360,1440,5760", help="comma-separated aircraft counts")
    ap.add_argument("--sim-seconds", type=float, default=10.0, help="measured sim seconds per count")
    ap.add_argument("--warmup", type=float, default=2.0, help="sim seconds before measuring")
    ap.add_argument("--networks", default="9", help="SimConfig.networks (default: groups of 9)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the plain-pymavlink ratio")
    ap.add_argument("--profile", default=None, help="write a cProfile of the measured part (last count)")
    ap.add_argument("--json", default=None, help="also write the results as JSON here")
    ap.add_argument("--_controller", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._controller:
        return _controller_main()
    logging.basicConfig(level=logging.WARNING)
    print(_machine())
    rows = []
    for n in (int(x) for x in args.counts.split(",")):
        rows.append(run_one(n, args.sim_seconds, args.warmup, not args.no_baseline, args.profile, args.networks))
        r = rows[-1]
        print(f"N={n}: {json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})}",
              flush=True)
    hdr = ("N", "RTF", "ms/frame", "msg out/s", "msg in/s", "dgram out/s", "sim CPU s", "ctl CPU s",
           "sim RSS MB", "ctl RSS MB", "pymavlink s/sim s (sim|ctl)", "pm / our wall")
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for r in rows:
        wall_per_sim = r["wall_s"] / r["sim_s"]
        pm = (f"{r['pm_sim_side_s']:.3f} \\| {r['pm_ctl_side_s']:.3f}" if "pymavlink" in r else "-")
        ratio = (f"{(r['pm_sim_side_s']) / wall_per_sim:.2f}" if "pymavlink" in r else "-")
        print(f"| {r['n']} | {r['rtf']:.2f} | {r['ms_per_frame']:.2f} | {r['msgs_out_per_s']:.0f} | "
              f"{r['msgs_in_per_s']:.0f} | {r['dgrams_out_per_s']:.0f} | {r['sim_cpu_s']:.2f} | {r['ctl_cpu_s']:.2f} | "
              f"{r['sim_rss_mb']:.0f} | {r['ctl_rss_mb']:.0f} | {pm} | {ratio} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
