#!/usr/bin/env python3
"""goniod's soak: a simulated scan loop under every fault it must survive, for a bounded time.

    sudo python3 tests/soak/soak.py --goniod build/daemon/goniod --minutes 20

goniod --sim serves its API on loopback with its state directory on a tmpfs of its own (so the
soak needs root, to mount it). While scans run one after another, the soak
  - sends an e-stop every few seconds (TCP and the Unix socket by turns) and times its answer,
    then clears the rig and resumes the scan it paused;
  - injects drive faults and camera faults through gonio-sim's control registers (Modbus TCP);
  - SIGKILLs goniod and starts it again on the same state;
  - fills the state directory's disk to its last byte, and empties it again;
  - keeps slow clients (a byte now and then) and hostile ones (garbage bytes) on the API.
It checks, after every restart and at the end, that no committed view was lost and none is
there twice (journal rows and view folders), and counts goniod exits it did not cause.
Prints a table, writes soak.json; exits 1 where a view was lost or duplicated, an e-stop went
unanswered or took over --max-estop-ms, or goniod exited by itself.

Seeded (--seed): the same schedule of injections for the same seed.
"""

import argparse
import http.client
import json
import os
import random
import re
import shutil
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time

SCAN = """name = "soak"
[object]
mesh = "torus"
radius_mm = 120
[planner]
strategy = "planner"
seed = {seed}
atlas = 32
sphere_points = 12
refine_evaluations = 8
[budget]
views = 6
"""


class UnixHTTPConnection(http.client.HTTPConnection):
    def __init__(self, path, timeout):
        super().__init__("localhost", timeout=timeout)
        self.path = path

    def connect(self):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(self.timeout)
        self.sock.connect(self.path)


class Goniod:
    """goniod --sim as a process: started, killed, started again on the same state."""

    def __init__(self, binary, state, log, extra=()):
        self.binary, self.state, self.log, self.extra = binary, state, log, list(extra)
        self.proc = None
        self.port = self.modbus = None
        self.token = None
        self.socket = os.path.join(state, "goniod.sock")

    def start(self):
        self.proc = subprocess.Popen(
            [self.binary, "--sim", "--state-dir", self.state, "--api-port", "0", "--fit-atlas", "0",
             "--time-scale", "40", "--log-level", "info"] + self.extra,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        deadline = time.monotonic() + 60
        for line in self.proc.stdout:
            self.log.write(line)
            m = re.search(r"simulated gantry on 127\.0\.0\.1:(\d+)", line)
            if m:
                self.modbus = int(m.group(1))
            m = re.search(r"API on http://127\.0\.0\.1:(\d+) \(token in (.*)\) and", line)
            if m:
                self.port = int(m.group(1))
                with open(m.group(2)) as f:
                    self.token = f.read().strip()
                break
            if time.monotonic() > deadline:
                raise RuntimeError("goniod did not start within 60 s")
        if not self.port:
            raise RuntimeError("goniod exited at start: see soak-goniod.log")
        threading.Thread(target=self._drain, args=(self.proc,), daemon=True).start()

    def _drain(self, proc):
        for line in proc.stdout:
            self.log.write(line)

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def exited(self):
        return self.proc.poll() is not None

    def rss_mb(self):
        try:
            with open("/proc/%d/status" % self.proc.pid) as f:
                return int(f.read().split("VmRSS:")[1].split()[0]) / 1024.0
        except (OSError, IndexError):
            return 0.0

    def request(self, method, path, body=None, via="tcp", timeout=10.0):
        """(status, parsed JSON or None); (0, None) if no answer came."""
        conn = (UnixHTTPConnection(self.socket, timeout) if via == "unix"
                else http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout))
        headers = {"Authorization": "Bearer " + self.token}
        if body is not None:
            headers["Content-Type"] = "application/toml" if isinstance(body, str) else "application/json"
            body = body if isinstance(body, str) else json.dumps(body)
        try:
            conn.request(method, path, body=body, headers=headers)
            r = conn.getresponse()
            data = r.read()
            try:
                return r.status, json.loads(data)
            except ValueError:
                return r.status, None
        except (OSError, http.client.HTTPException):
            return 0, None
        finally:
            conn.close()

    def modbus_write(self, unit, register, value):
        """Writes one holding register of gonio-sim (function 6) over Modbus TCP."""
        pdu = struct.pack(">BHH", 6, register, value)
        frame = struct.pack(">HHHB", 1, 0, len(pdu) + 1, unit) + pdu
        with socket.create_connection(("127.0.0.1", self.modbus), timeout=5) as s:
            s.sendall(frame)
            s.recv(260)


class Disk:
    """A tmpfs for the state directory, and a ballast that fills it."""

    def __init__(self, path, size):
        self.path = path
        os.makedirs(path, exist_ok=True)
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=" + size, "tmpfs", path], check=True)
        self.ballast = os.path.join(path, "ballast")

    def fill(self):
        fd = os.open(self.ballast, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        chunk = b"x" * (1 << 20)
        try:
            while len(chunk) >= 512:
                try:
                    if os.write(fd, chunk) < len(chunk):
                        chunk = chunk[: len(chunk) // 2]
                except OSError:
                    chunk = chunk[: len(chunk) // 2]
        finally:
            os.close(fd)

    def empty(self):
        try:
            os.remove(self.ballast)
        except FileNotFoundError:
            pass

    def unmount(self):
        subprocess.run(["umount", "-l", self.path], check=False)


class Pests:
    """Slow and hostile clients on the API, on threads of their own, until stopped."""

    def __init__(self, goniod, seed, slow=8):
        self.goniod, self.stop = goniod, threading.Event()
        self.requests = 0
        self.threads = [threading.Thread(target=self._slow, args=(k,), daemon=True) for k in range(slow)]
        self.threads.append(threading.Thread(target=self._hostile, args=(random.Random(seed),), daemon=True))
        for t in self.threads:
            t.start()

    def _slow(self, k):
        head = "POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nContent-Length: 40\r\n\r\n"
        while not self.stop.is_set():
            try:
                with socket.create_connection(("127.0.0.1", self.goniod.port), timeout=5) as s:
                    for ch in (head if k % 2 else "GET /v1/status HTTP/1.1\r\n"):
                        s.sendall(ch.encode())
                        if self.stop.wait(0.5):
                            return
            except OSError:
                self.stop.wait(0.2)

    def _hostile(self, rnd):
        shapes = [lambda: bytes(rnd.getrandbits(8) for _ in range(rnd.randint(1, 600))),
                  lambda: b"POST /v1/rig/move HTTP/1.1\r\nContent-Length: 99999999\r\n\r\n{",
                  lambda: b"GET /" + b"../" * rnd.randint(1, 300) + b" HTTP/1.1\r\n\r\n",
                  lambda: b"POST /v1/scans HTTP/1.1\r\nContent-Length: 10\r\n\r\n[object\x00\xff"]
        while not self.stop.is_set():
            try:
                with socket.create_connection(("127.0.0.1", self.goniod.port), timeout=2) as s:
                    s.sendall(rnd.choice(shapes)())
                    s.settimeout(2)
                    s.recv(4096)
                self.requests += 1
            except OSError:
                pass
            self.stop.wait(0.2)

    def end(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=10)


def views_on_disk(state, scan):
    d = os.path.join(state, "scans", scan, "views")
    return sorted(int(n) for n in os.listdir(d) if re.fullmatch(r"\d{4}", n)) if os.path.isdir(d) else []


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--goniod", default="build/daemon/goniod")
    ap.add_argument("--minutes", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--estop-every", type=float, default=4.0, help="seconds between e-stops")
    ap.add_argument("--max-estop-ms", type=float, default=100.0)
    ap.add_argument("--out", default="soak.json")
    a = ap.parse_args()
    if os.geteuid() != 0:
        sys.exit("soak: needs root, to mount the tmpfs that it fills")
    rnd = random.Random(a.seed)
    root = tempfile.mkdtemp(prefix="gonio-soak-")
    disk = Disk(os.path.join(root, "state"), "256m")
    log = open("soak-goniod.log", "w")
    g = Goniod(os.path.abspath(a.goniod), disk.path, log)
    try:
        figures = soak(a, rnd, disk, g)
    finally:  # nothing left behind, whatever ended the soak
        if g.proc and not g.exited():
            g.kill()
        disk.unmount()
        shutil.rmtree(root, ignore_errors=True)
    for k, v in figures.items():
        print("%-18s %s" % (k, v))
    with open(a.out, "w") as f:
        json.dump(figures, f, indent=2)
    bad = (figures["views_lost"] or figures["views_duplicated"] or figures["unexpected_exits"] or
           figures["estops_unanswered"] or (figures["estops"] and figures["estop_max_ms"] > a.max_estop_ms))
    sys.exit(1 if bad else 0)


def soak(a, rnd, disk, g):
    g.start()
    pests = Pests(g, a.seed)
    rss = []  # goniod's resident memory, sampled every second: (MB at the start of a run, largest)

    figures = {"estop_ms": [], "estops_unanswered": 0, "faults": 0, "faults_survived": 0, "kills": 0,
               "kills_survived": 0, "disk_fills": 0, "views_committed": 0, "views_lost": 0,
               "views_duplicated": 0, "unexpected_exits": 0, "scans_completed": 0}
    seen = {}  # scan -> committed view indices seen so far
    pending_faults = []  # (scan, views committed when injected)
    scan = None
    end = time.monotonic() + a.minutes * 60
    next_estop = time.monotonic() + a.estop_every
    next_fault = time.monotonic() + rnd.uniform(8, 20)
    next_kill = time.monotonic() + rnd.uniform(40, 90)
    next_fill = time.monotonic() + rnd.uniform(60, 120)
    disk_full_until = None
    clear_camera_at = None
    last_print = 0.0

    def check_views(sid):
        status, body = g.request("GET", "/v1/scans/%s/views" % sid)
        if status != 200:
            return None
        rows = [v["index"] for v in body["views"]]
        figures["views_duplicated"] += len(rows) - len(set(rows))
        on_disk = views_on_disk(disk.path, sid)
        figures["views_duplicated"] += max(0, len(on_disk) - len(set(on_disk)))
        before = seen.get(sid, set())
        figures["views_lost"] += len(before - set(rows))
        seen[sid] = before | set(rows)
        return set(rows)

    while time.monotonic() < end:
        now = time.monotonic()
        if g.exited():
            figures["unexpected_exits"] += 1
            print("soak: goniod exited by itself (%s); started again" % g.proc.returncode, flush=True)
            g.start()
        if scan is None:
            status, body = g.request("POST", "/v1/scans", SCAN.format(seed=rnd.randint(1, 10 ** 6)))
            if status == 201:
                scan = body["id"]
                g.request("POST", "/v1/scans/%s/start" % scan)
        if scan:
            status, info = g.request("GET", "/v1/scans/" + scan)
            if status == 200:
                rows = check_views(scan)
                if rows is not None:
                    for f in list(pending_faults):
                        if len(rows) > f[1] or info["state"] == "completed":
                            figures["faults_survived"] += 1
                            pending_faults.remove(f)
                if info["state"] == "completed":
                    figures["scans_completed"] += 1
                    figures["views_committed"] += len(seen.get(scan, ()))
                    g.request("DELETE", "/v1/scans/" + scan)
                    seen.pop(scan, None)
                    scan = None
                elif info["state"] == "paused" and disk_full_until is None and clear_camera_at is None:
                    g.request("POST", "/v1/rig/clear")
                    g.request("POST", "/v1/scans/%s/resume" % scan)
        if now >= next_estop:
            via = "unix" if rnd.random() < 0.5 else "tcp"
            t0 = time.perf_counter()
            status, _ = g.request("POST", "/v1/rig/estop", via=via, timeout=5)
            if status == 200:
                figures["estop_ms"].append((time.perf_counter() - t0) * 1000)
            else:
                figures["estops_unanswered"] += 1
            next_estop = now + a.estop_every
        if now >= next_fault and scan:
            _, info = g.request("GET", "/v1/scans/" + scan)
            done = len(seen.get(scan, ()))
            if rnd.random() < 0.5:
                g.modbus_write(rnd.randint(1, 4), 33, 2)  # a drive fault on one axis; clear() resets it
            else:
                g.modbus_write(100, 3, 1)  # the camera stops delivering
                clear_camera_at = now + rnd.uniform(1, 3)
            figures["faults"] += 1
            pending_faults.append((scan, done))
            next_fault = now + rnd.uniform(8, 20)
        if clear_camera_at and now >= clear_camera_at:
            g.modbus_write(100, 3, 0)
            clear_camera_at = None
        if now >= next_kill and disk_full_until is None:  # goniod cannot open its journal on a full disk
            g.kill()
            figures["kills"] += 1
            g.start()
            pests.goniod = g
            ok = all(check_views(s) is not None for s in list(seen))
            figures["kills_survived"] += ok
            clear_camera_at = None  # a new simulator: its camera works
            next_kill = now + rnd.uniform(40, 90)
        if now >= next_fill and disk_full_until is None:
            disk.fill()
            figures["disk_fills"] += 1
            disk_full_until = now + rnd.uniform(5, 15)
        if disk_full_until and now >= disk_full_until:
            disk.empty()
            disk_full_until = None
            next_fill = now + rnd.uniform(60, 120)
        if not rss or now - rss[-1][0] >= 1.0:
            rss.append((now, g.rss_mb()))
        if now - last_print > 10:
            ms = figures["estop_ms"]
            used = shutil.disk_usage(disk.path)
            print("soak: %4.0f s left: %d e-stops (max %.1f ms), %d faults, %d kills, %d fills, %d scans done, disk %.0f%%" %
                  (end - now, len(ms), max(ms) if ms else 0, figures["faults"], figures["kills"], figures["disk_fills"],
                   figures["scans_completed"], 100.0 * used.used / used.total), flush=True)
            last_print = now
        time.sleep(0.1)  # the soak's own pace; nothing here waits on goniod by sleeping

    disk.empty()
    if scan:
        check_views(scan)
        figures["views_committed"] += len(seen.get(scan, ()))
    pests.end()
    g.proc.send_signal(signal.SIGTERM)
    try:
        g.proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        g.kill()

    ms = figures.pop("estop_ms")
    figures["estops"] = len(ms)
    figures["estop_median_ms"] = round(statistics.median(ms), 2) if ms else None
    figures["estop_max_ms"] = round(max(ms), 2) if ms else None
    figures["hostile_requests"] = pests.requests
    figures["goniod_rss_max_mb"] = round(max(r for _, r in rss), 1) if rss else None
    figures["goniod_rss_last_mb"] = round(rss[-1][1], 1) if rss else None
    figures["minutes"] = a.minutes
    figures["seed"] = a.seed
    return figures


if __name__ == "__main__":
    main()
