#!/usr/bin/env python3
"""Receive and decode tagtruth's native telemetry packets (versions 1 and 2).

Standard library only; numpy is used by to_arrays() when it is installed. The layouts
and the version rule are in README.md, "The native packet".

As a module:

    from tagtruth_client import Receiver
    with Receiver(port=47800) as rx:
        for packet in rx.packets(count=100, timeout_s=5.0):
            print(packet["frame"], packet["roll_rad"], packet.get("nis"))

As a program (prints one line per packet, or writes a CSV):

    python3 tagtruth_client.py [--port 47800] [--group 239.255.47.80] [--count N]
                               [--timeout S] [--csv OUT] [--ready FILE]
"""

import argparse
import math
import socket
import struct
import sys
import zlib

MAGIC = 0x52544754  # the bytes 'T' 'G' 'T' 'R'

# Version 1: 208 bytes. Version 2 keeps bytes 0..201 of version 1 and appends fields.
_V1_BODY = struct.Struct("<IHHIIQqqq19dH")  # bytes 0..201
_V1_TAIL = struct.Struct("<HI")  # reserved, CRC
_V2_TAIL = struct.Struct("<BBq6ddIII")  # bytes 202..279
SIZES = {1: 208, 2: 280}
assert _V1_BODY.size == 202 and _V1_BODY.size + _V1_TAIL.size == SIZES[1]
assert _V1_BODY.size + _V2_TAIL.size == SIZES[2]

V1_FIELDS = (
    ["version", "length", "seq", "flags", "frame", "capture_us", "send_us", "wall_offset_us"]
    + ["roll_rad", "pitch_rad", "yaw_rad"]
    + ["roll_rate_rad_s", "pitch_rate_rad_s", "yaw_rate_rad_s"]
    + ["p_rad_s", "q_rad_s", "r_rad_s"]
    + ["sigma_roll_rad", "sigma_pitch_rad", "sigma_yaw_rad"]
    + ["sigma_p_rad_s", "sigma_q_rad_s", "sigma_r_rad_s"]
    + ["qw", "qx", "qy", "qz", "tags_used"]
)
V2_FIELDS = [
    "tracking", "pivot_state", "mid_exposure_us",
    "cov_rr", "cov_rp", "cov_ry", "cov_pp", "cov_py", "cov_yy",
    "nis", "loop_latency_us", "reinitialisations",
]
TRACKING_NAMES = {0: "searching", 1: "tracked", 2: "lost"}

# Status flag bits (docs/telemetry.md "The native packet").
FLAG_INITIALISED = 1 << 0
FLAG_MEASUREMENT_USED = 1 << 1
FLAG_OUTLIER = 1 << 2
FLAG_NO_TAGS = 1 << 3
FLAG_CALIBRATED = 1 << 4
FLAG_PIVOT_PRIOR = 1 << 5
FLAG_PIVOT_MOVED = 1 << 6
FLAG_REINITIALISED = 1 << 7


class DecodeError(ValueError):
    """A datagram that is not a valid packet; .reason is one of
    'bad length', 'bad magic', 'bad version', 'bad CRC' (as tagtruth listen counts them)."""

    def __init__(self, reason):
        super().__init__(reason)
        self.reason = reason


def decode(data):
    """Decodes one datagram into a dict of fields (names as in V1_FIELDS, V2_FIELDS).

    Raises DecodeError for anything that is not exactly one valid packet of a known
    version: the rule of docs/telemetry.md "The native packet" (magic, then version, then length,
    then CRC over everything before the last four bytes)."""
    if len(data) < 8:
        raise DecodeError("bad length")
    magic, version, length = struct.unpack_from("<IHH", data, 0)
    if magic != MAGIC:
        raise DecodeError("bad magic")
    if version not in SIZES:
        raise DecodeError("bad version")
    if length != SIZES[version] or len(data) != length:
        raise DecodeError("bad length")
    (crc,) = struct.unpack_from("<I", data, length - 4)
    if zlib.crc32(data[: length - 4]) != crc:
        raise DecodeError("bad CRC")
    packet = dict(zip(["magic"] + V1_FIELDS, _V1_BODY.unpack_from(data, 0)))
    del packet["magic"]
    if version >= 2:
        packet.update(zip(V2_FIELDS, _V2_TAIL.unpack_from(data, _V1_BODY.size)))
    return packet


def covariance(packet):
    """The 3x3 attitude covariance (rad^2) of a version-2 packet as nested lists, or
    the diagonal from the sigmas of a version-1 packet."""
    if packet["version"] >= 2:
        rr, rp, ry = packet["cov_rr"], packet["cov_rp"], packet["cov_ry"]
        pp, py, yy = packet["cov_pp"], packet["cov_py"], packet["cov_yy"]
        return [[rr, rp, ry], [rp, pp, py], [ry, py, yy]]
    s = [packet["sigma_roll_rad"], packet["sigma_pitch_rad"], packet["sigma_yaw_rad"]]
    return [[s[i] * s[j] if i == j else 0.0 for j in range(3)] for i in range(3)]


def to_arrays(packets):
    """Column arrays of a list of decoded packets: numpy arrays when numpy is installed,
    lists otherwise. Fields a version-1 packet lacks are NaN."""
    names = V1_FIELDS + V2_FIELDS
    columns = {n: [p.get(n, math.nan) for p in packets] for n in names}
    try:
        import numpy as np  # optional
    except ImportError:
        return columns
    return {n: np.asarray(v) for n, v in columns.items()}


class Receiver:
    """A UDP socket on `port` (IPv4; joins `group` if given) that yields decoded packets
    and counts what it rejected, by reason."""

    def __init__(self, port=47800, group=None, interface_ip="0.0.0.0"):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind((group or "", port))
        if group:
            mreq = socket.inet_aton(group) + socket.inet_aton(interface_ip)
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        self.received = 0
        self.accepted = 0
        self.rejected = {"bad length": 0, "bad magic": 0, "bad version": 0, "bad CRC": 0}

    def close(self):
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def packets(self, count=0, timeout_s=None):
        """Yields decoded packets until `count` were accepted (0: no limit) or no datagram
        came for `timeout_s` seconds (None: wait for ever)."""
        self.sock.settimeout(timeout_s)
        while count == 0 or self.accepted < count:
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                return
            self.received += 1
            try:
                packet = decode(data)
            except DecodeError as e:
                self.rejected[e.reason] += 1
                continue
            self.accepted += 1
            yield packet


def _format(value):
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back to the same double
    return str(value)


def main(argv=None):
    ap = argparse.ArgumentParser(description="Receive tagtruth native packets (v1 and v2).")
    ap.add_argument("--port", type=int, default=47800)
    ap.add_argument("--group", help="multicast group to join")
    ap.add_argument("--count", type=int, default=0, help="stop after N valid packets")
    ap.add_argument("--timeout", type=float, default=None, help="stop after S s of silence")
    ap.add_argument("--csv", help="write every field of every packet to this CSV file")
    ap.add_argument("--ready", help="create this file once the socket is bound")
    args = ap.parse_args(argv)

    with Receiver(args.port, args.group) as rx:
        if args.ready:
            open(args.ready, "w").close()
        out = open(args.csv, "w") if args.csv else None
        names = V1_FIELDS + V2_FIELDS
        if out:
            out.write(",".join(names) + "\n")
        for p in rx.packets(args.count, args.timeout):
            if out:
                out.write(",".join(_format(p[n]) if n in p else "" for n in names) + "\n")
            else:
                print(p["seq"], p["frame"], *(round(math.degrees(p[k]), 4)
                      for k in ("roll_rad", "pitch_rad", "yaw_rad")), flush=True)
        if out:
            out.close()
        rejected = sum(rx.rejected.values())
        print(f"tagtruth_client: {rx.received} datagrams, {rx.accepted} packets accepted, "
              f"{rejected} rejected ({', '.join(f'{k} {v}' for k, v in rx.rejected.items())})",
              file=sys.stderr)
        return 0 if args.count == 0 or rx.accepted >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
