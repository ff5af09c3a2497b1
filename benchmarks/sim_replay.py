"""The vehicle simulator alone, on the input of a recorded ``fwswarm run``: its CPU per frame and every byte it sends.

``record`` runs ``fwswarm run MISSION ...`` in a tree with a hook (a ``sitecustomize`` in a temporary folder on
``PYTHONPATH``) that keeps what the simulator process's poll returned, batch by batch with the frame it came in, and
its configuration, in a pickle. ``replay`` feeds that input to a :class:`vehicle_sim.server.VehicleSim` of the tree it
runs in, in the same batches at the same frames, with a wall clock that moves only when the input of a frame is
used up, and the sends captured instead of sent: no sockets, no other process, so its CPU is the simulator's own
work per frame (system calls aside) and nearly free of the machine's load. It prints JSON: CPU seconds
(``thread_time``) of the whole replay, from frame 1 and from frame 100, datagrams and bytes sent, a digest of every
datagram in order with its endpoint, destination and frame, and of the final fleet state. Two trees that send the
same bytes give the same digests.

Example (A = a checkout of the commit before, B = this tree)::

    python benchmarks/sim_replay.py record /tmp/b40.pkl --tree /work/ab0 -- missions/paper-b-obstacles.yaml --t-end 40
    PYTHONPATH=/work/ab0 python benchmarks/sim_replay.py replay /tmp/b40.pkl      # run in A
    PYTHONPATH=.         python benchmarks/sim_replay.py replay /tmp/b40.pkl      # run in B
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

_HOOK = '''
import os, pickle, sys
if "--prestart" in sys.argv and "vehicles" in sys.argv and os.environ.get("SIM_REPLAY_RECORD"):
    import vehicle_sim.server as _s
    _init, _poll, _run = _s.VehicleSim.__init__, _s.VehicleSim._poll, _s.VehicleSim.run
    rec = {"batches": []}
    def __init__(self, config, **k):
        rec["config"] = config
        _init(self, config, **k)
    def poll(self, timeout):
        out = _poll(self, timeout)
        if out:
            rec["batches"].append((self.core.frame, out))
        return out
    def run(self, duration=None):
        rec["duration"] = duration
        try:
            return _run(self, duration)
        finally:
            with open(os.environ["SIM_REPLAY_RECORD"], "wb") as f:
                pickle.dump(rec, f)
    _s.VehicleSim.__init__, _s.VehicleSim._poll, _s.VehicleSim.run = __init__, poll, run
'''


def record(out: Path, tree: Path, run_args: list[str]) -> int:
    """Run ``fwswarm run RUN_ARGS`` in ``tree`` and keep the simulator's input in ``out``; the run's exit status."""
    with tempfile.TemporaryDirectory() as hook:
        (Path(hook) / "sitecustomize.py").write_text(_HOOK)
        env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{hook}", SIM_REPLAY_RECORD=str(out.resolve()))
        cmd = [sys.executable, "-m", "gcs.cli.main", "run", *run_args, "--no-dashboard", "--no-figures"]
        return subprocess.run(cmd, cwd=tree, env=env, check=False).returncode


def replay(path: Path) -> dict[str, Any]:
    """Replay the recorded input (:func:`record`) against the simulator importable here; the JSON summary."""
    import protocol.udp as udp
    from vehicle_sim.cli import _warm_up
    from vehicle_sim.server import VehicleSim

    with open(path, "rb") as f:
        rec = pickle.load(f)  # noqa: S301 - our own recording
    batches = rec["batches"]
    clock = [1000.0]
    sim = VehicleSim(rec["config"], wall_clock=lambda: clock[0])
    sim.open()
    port_ep = {ep.address[1]: e for e, ep in enumerate(sim._eps)}
    sent: list[tuple[int, Any, bytes, int]] = []

    def send_to(self: Any, data: bytes, addr: Any) -> bool:
        sent.append((port_ep[self.address[1]], addr, bytes(data), sim.core.frame))
        return True

    udp.UdpEndpoint.send_to = send_to  # type: ignore[method-assign]
    pos = [0]

    def poll(timeout: float) -> list[Any]:
        clock[0] += 1e-4
        if pos[0] < len(batches) and batches[pos[0]][0] <= sim.core.frame:
            pos[0] += 1
            return list(batches[pos[0] - 1][1])
        clock[0] += max(timeout, 0.0)  # this frame's input is used up: let its deadlines pass
        return []

    sim._poll = poll  # type: ignore[method-assign]
    _warm_up(rec["config"])
    marks: dict[int, float] = {}
    step = sim.step_frame

    def step_frame() -> None:
        if sim.core.frame in (1, 100):
            marks[sim.core.frame] = time.thread_time()
        step()

    sim.step_frame = step_frame  # type: ignore[method-assign]
    t0 = time.thread_time()
    try:
        sim.run(duration=rec["duration"])
    finally:
        t1 = time.thread_time()
        sim.close()
    h = hashlib.sha256()
    for e, addr, data, frame in sent:
        h.update(repr((e, addr, frame)).encode())
        h.update(data)
    s = sim.core.fleet.s
    return {"cpu": round(t1 - t0, 3), "cpu_from1": round(t1 - marks.get(1, t0), 3),
            "cpu_from100": round(t1 - marks.get(100, t0), 3), "frames": sim.core.frame, "datagrams": len(sent),
            "bytes": sum(len(d) for _, _, d, _ in sent), "digest": h.hexdigest()[:16],
            "state": hashlib.sha256(s.pos.tobytes() + s.phi.tobytes() + s.v.tobytes()).hexdigest()[:16],
            "input_left": len(batches) - pos[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("record", help="record a run's simulator input")
    r.add_argument("out", type=Path)
    r.add_argument("--tree", type=Path, default=Path(__file__).resolve().parents[1])
    r.add_argument("run_args", nargs=argparse.REMAINDER, help="-- MISSION [fwswarm run options]")
    p = sub.add_parser("replay", help="replay a recording against this tree")
    p.add_argument("recording", type=Path)
    a = ap.parse_args()
    if a.what == "record":
        args = a.run_args[1:] if a.run_args[:1] == ["--"] else a.run_args
        sys.exit(record(a.out, a.tree.resolve(), args))
    sys.stdout.write(json.dumps(replay(a.recording)) + "\n")


if __name__ == "__main__":
    main()
