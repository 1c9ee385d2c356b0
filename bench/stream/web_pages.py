#!/usr/bin/env python3
"""Pages of the live web view for the streaming benchmark: N clients reading the daemon's
server-sent events (`/api/events`) as a browser does, and K stuck ones that connect and never
read, so the benchmark measures what watching costs the setpoint path.

    web_pages.py --url http://127.0.0.1:PORT --pages 10 --stuck 1 --duration 60

Connects as soon as the daemon listens (retrying for up to --duration), reads until
--duration has passed, then prints one JSON line: frames and bytes each reading page got.
Loopback only; every wait is bounded.
"""

import argparse
import json
import socket
import threading
import time
from urllib.parse import urlparse


def connect(host, port, deadline):
    while time.monotonic() < deadline:
        try:
            return socket.create_connection((host, port), timeout=2)
        except OSError:
            time.sleep(0.2)
    return None


def page(host, port, deadline, stuck, out, i):
    s = connect(host, port, deadline)
    if s is None:
        out[i] = {"error": "no connection"}
        return
    s.sendall(b"GET /api/events HTTP/1.1\r\nHost: bench\r\nAccept: text/event-stream\r\n\r\n")
    frames = nbytes = 0
    if stuck:
        # Never read: the server's writes back up in the socket buffers.
        while time.monotonic() < deadline:
            time.sleep(0.5)
    else:
        s.settimeout(1.0)
        while time.monotonic() < deadline:
            try:
                chunk = s.recv(65536)
            except socket.timeout:
                continue
            if not chunk:
                break
            nbytes += len(chunk)
            frames += chunk.count(b"\ndata:") + chunk.startswith(b"data:")
    s.close()
    out[i] = {"frames": frames, "bytes": nbytes, "stuck": stuck}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", required=True)
    ap.add_argument("--pages", type=int, default=1)
    ap.add_argument("--stuck", type=int, default=0)
    ap.add_argument("--duration", type=float, default=60.0)
    a = ap.parse_args()
    u = urlparse(a.url)
    deadline = time.monotonic() + a.duration
    n = a.pages + a.stuck
    out = [None] * n
    threads = [
        threading.Thread(target=page, args=(u.hostname, u.port, deadline, i >= a.pages, out, i))
        for i in range(n)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(a.duration + 5)
    print(json.dumps({"pages": a.pages, "stuck": a.stuck, "clients": out}))


if __name__ == "__main__":
    main()
