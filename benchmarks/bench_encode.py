"""``protocol.codec.Encoder.encode`` against pymavlink's own ``pack``, per message, interleaved.

The messages the controllers and the station send most: SET_POSITION_TARGET_LOCAL_NED (one per aircraft and
frame), COMMAND_INT (the ArduPlane adapter's two per aircraft and frame), HEARTBEAT. Prints microseconds per
message for each, fastest and median of ``--rounds`` interleaved rounds, and the ratio.

Example::

    python benchmarks/bench_encode.py --rounds 7
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import timeit

from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--number", type=int, default=20000)
    a = ap.parse_args()
    print(f"# {platform.node()} {platform.machine()} cores={os.cpu_count()} python={platform.python_version()} "
          f"load={os.getloadavg()[0]:.1f}")
    msgs = {
        "SET_POSITION_TARGET_LOCAL_NED": mav.MAVLink_set_position_target_local_ned_message(
            1234, 3, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, 0.6, 0, 0, 0, 0, 0, 0, 0.01),
        "COMMAND_INT": mav.MAVLink_command_int_message(3, 1, 0, 43000, 0, 0, 270.0, 1.0, 0, 0, 0, 0, 0),
        "HEARTBEAT": mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3),
    }
    enc = Encoder(250, 191)
    ref = mav.MAVLink(None, srcSystem=250, srcComponent=191)
    for name, msg in msgs.items():
        ours: list[float] = []
        theirs: list[float] = []
        for _ in range(a.rounds):
            ours.append(timeit.timeit(lambda m=msg: enc.encode(m), number=a.number) / a.number * 1e6)
            theirs.append(timeit.timeit(lambda m=msg: m.pack(ref), number=a.number) / a.number * 1e6)
        print(f"{name:30s} Encoder.encode fastest {min(ours):.2f} us median {statistics.median(ours):.2f} us; "
              f"pymavlink pack fastest {min(theirs):.2f} us median {statistics.median(theirs):.2f} us; "
              f"ratio (median) {statistics.median(theirs) / statistics.median(ours):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
