#!/usr/bin/env python3
"""Measures what the hardening promises, against the built tagtruth binary.

  scripts/measure_robustness.py slowloris [--binary B] [--clients 20] [--seconds 10]
      `tagtruth run` with the live page on loopback; N clients each send one header line
      a second and never finish their request. Meanwhile /status.json is fetched every
      0.25 s: prints the slowest answer. Then SIGINT: prints how long run took to exit.

  scripts/measure_robustness.py sigkill [--binary B] [--seconds 10]
      `tagtruth run --csv` for S seconds, then SIGKILL: prints how far before the kill the
      last row on disk was captured (CLOCK_MONOTONIC, the clock t_s is stamped with in
      the simulator's real-time mode), and that the rows before it are in order.

Exit status 0 when the figures meet the acceptance (1 s / 2 s / 1 s), 1 otherwise.
"""
import argparse
import csv
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_BINARY = os.path.join(HERE, "..", "build", "rel", "firmware", "tagtruth")


def start_run(binary, args):
    return subprocess.Popen([binary, "run"] + args, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)


def wait_line(proc, pattern, timeout_s):
    """Reads proc's output until a line matches; returns the match (None on timeout)."""
    found = {}

    def reader():
        for line in proc.stdout:
            m = re.search(pattern, line)
            if m:
                found["m"] = m
                return

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    t.join(timeout_s)
    return found.get("m")


def drain(proc):
    threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()


def get_status(port, timeout_s=5.0):
    t0 = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        s.settimeout(timeout_s)
        s.sendall(b"GET /status.json HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    ok = data.startswith(b"HTTP/1.1 200")
    return ok, time.monotonic() - t0


def slowloris(args):
    proc = start_run(args.binary, ["--live", "127.0.0.1:0"])
    m = wait_line(proc, r"live view: http://[^:]+:(\d+)/", 30)
    if not m:
        print("run did not print its live view address")
        proc.kill()
        return 1
    port = int(m.group(1))
    drain(proc)
    stop = threading.Event()
    clients = []
    for _ in range(args.clients):
        s = socket.create_connection(("127.0.0.1", port))
        s.sendall(b"GET / HTTP/1.1\r\n")
        clients.append(s)

    def drip():
        # Reconnects a client the server closed (the header deadline), as an attacker would.
        while not stop.is_set():
            for i, s in enumerate(clients):
                try:
                    s.sendall(b"X-Slow: 1\r\n")
                except OSError:
                    try:
                        s.close()
                        clients[i] = socket.create_connection(("127.0.0.1", port))
                        clients[i].sendall(b"GET / HTTP/1.1\r\n")
                    except OSError:
                        pass
            stop.wait(1.0)

    dripper = threading.Thread(target=drip, daemon=True)
    dripper.start()
    worst, failures, tries = 0.0, 0, 0
    t_end = time.monotonic() + args.seconds
    while time.monotonic() < t_end:
        tries += 1
        try:
            ok, dt = get_status(port)
        except OSError:
            ok, dt = False, 5.0
        failures += 0 if ok else 1
        worst = max(worst, dt)
        time.sleep(0.25)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    exit_s = time.monotonic() - t0
    stop.set()
    for s in clients:
        s.close()
    print(f"slowloris: {args.clients} slow clients for {args.seconds:.0f} s: /status.json "
          f"{tries - failures}/{tries} answered, slowest {worst * 1000:.0f} ms; "
          f"SIGINT -> exit {code} after {exit_s * 1000:.0f} ms")
    return 0 if failures == 0 and worst < 1.0 and exit_s < 2.0 and code == 0 else 1


def sigkill(args):
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "k.csv")
        proc = start_run(args.binary, ["--no-live", "--csv", path])
        drain(proc)
        time.sleep(args.seconds)
        t_kill = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    if not rows:
        print("sigkill: no rows on disk")
        return 1
    frames = [int(r["frame"]) for r in rows]
    # Sequence gaps are frames the simulated camera dropped while the loop was behind
    # (counted by run as "dropped"), not rows lost: rows are written in order.
    ordered = all(b > a for a, b in zip(frames, frames[1:]))
    lag = t_kill - float(rows[-1]["t_s"])
    print(f"sigkill: killed after {args.seconds:.0f} s: {len(rows)} rows on disk, frames "
          f"{frames[0]}..{frames[-1]} ({frames[-1] - frames[0] + 1 - len(rows)} dropped by the "
          f"camera{'' if ordered else ', OUT OF ORDER'}); the last row on disk was captured "
          f"{lag * 1000:.0f} ms before the kill")
    return 0 if ordered and lag <= 1.0 else 1


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["slowloris", "sigkill"])
    p.add_argument("--binary", default=DEFAULT_BINARY)
    p.add_argument("--clients", type=int, default=20)
    p.add_argument("--seconds", type=float, default=10.0)
    args = p.parse_args()
    return slowloris(args) if args.what == "slowloris" else sigkill(args)


if __name__ == "__main__":
    sys.exit(main())
