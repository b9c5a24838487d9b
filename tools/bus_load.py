#!/usr/bin/env python3
"""Bus load per DroneCAN data type from a candump -L log (a session's can.log).

    tools/bus_load.py CAN_LOG [FROM_S TO_S]

Frames/s and kbit/s per data type over a window in seconds from the log's first frame (default:
the whole log). Bits per extended frame: 67 + 8 x DLC nominal, and with worst-case bit stuffing as
transport::frame_bits() (drivers/transport/src/inprocess_bus.cpp); % is of 1 Mbit/s, stuffed.
Message types by data type ID, anonymous frames by their discriminator's low bits (Allocation),
service frames by their service type ID.
"""
import collections
import re
import sys

MESSAGES = {1030: "esc.RawCommand", 1034: "esc.Status", 1003: "ahrs.RawIMU", 341: "NodeStatus",
            1100: "safety.ArmingStatus", 20000: "ardupilot.SafetyState", 1: "Allocation"}
SERVICES = {1: "GetNodeInfo", 11: "param.GetSet", 10: "param.ExecuteOpcode", 5: "RestartNode"}
LINE = re.compile(r"\((\d+\.\d+)\) \S+ ([0-9A-Fa-f]+)#([0-9A-Fa-f]*)")


def kind(can_id):
    if can_id & 0x80:
        service = SERVICES.get((can_id >> 16) & 0xFF, str((can_id >> 16) & 0xFF))
        return f"{service} {'request' if (can_id >> 15) & 1 else 'response'}"
    if can_id & 0x7F == 0:
        return "anonymous " + MESSAGES.get((can_id >> 8) & 0x3, str((can_id >> 8) & 0x3))
    data_type = (can_id >> 8) & 0xFFFF
    return MESSAGES.get(data_type, str(data_type))


def main():
    if len(sys.argv) not in (2, 4):
        sys.exit(__doc__)
    frames, nominal, stuffed = collections.Counter(), collections.Counter(), collections.Counter()
    t0 = first = last = None
    lo, hi = (float(sys.argv[2]), float(sys.argv[3])) if len(sys.argv) == 4 else (0.0, float("inf"))
    with open(sys.argv[1]) as log:
        for line in log:
            m = LINE.match(line)
            if not m:
                continue
            t, can_id, dlc = float(m.group(1)), int(m.group(2), 16), len(m.group(3)) // 2
            t0 = t if t0 is None else t0
            if not lo <= t - t0 < hi:
                continue
            first = t if first is None else first
            last = t
            k = kind(can_id)
            frames[k] += 1
            nominal[k] += 67 + 8 * dlc
            stuffed[k] += 67 + 8 * dlc + (54 + 8 * dlc - 1) // 4 + 3
    if first is None:
        sys.exit("no frames in the window")
    span = hi - lo if hi != float("inf") else last - first
    print(f"{span:.1f} s from {lo:g} s")
    print(f"{'data type':28s} {'frames/s':>9s} {'kbit/s':>8s} {'stuffed':>8s} {'%':>6s}")
    rows = sorted(frames, key=lambda k: -stuffed[k]) + ["total"]
    for k in rows:
        f, n, w = ((sum(c.values()) for c in (frames, nominal, stuffed)) if k == "total"
                   else (frames[k], nominal[k], stuffed[k]))
        print(f"{k:28s} {f / span:9.1f} {n / span / 1e3:8.1f} {w / span / 1e3:8.1f} "
              f"{w / span / 1e4:6.2f}")


if __name__ == "__main__":
    main()
