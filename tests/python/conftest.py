"""goniod --sim as a process for the Python client's tests: a fresh state directory, named tokens
of each role, a port of its own (kept across a restart), optionally TLS with a CA made here."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

SOURCE = Path(os.environ.get("GONIO_SOURCE_DIR", Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(SOURCE / "daemon" / "api" / "python"))

GONIOD = os.environ.get("GONIOD_BINARY", str(SOURCE / "build" / "daemon" / "goniod"))
OPENSSL = os.environ.get("GONIO_OPENSSL", "openssl")
TOKENS = {
    "observer": "observer-secret-0123456789abcdef0123456789",
    "operator": "operator-secret-0123456789abcdef0123456789",
    "admin": "admin-secret-0123456789abcdef0123456789abcd",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spec(views: int, seed: int = 1) -> str:
    """A small planned scan of the simulator's own object."""
    return (
        f'name = "python"\n[object]\nmesh = "torus"\nradius_mm = 120\n[planner]\nstrategy = "planner"\nseed = {seed}\n'
        f"atlas = 48\nsphere_points = 16\nrefine_evaluations = 12\n[budget]\nviews = {views}\n"
    )


class Goniod:
    """goniod --sim on `state`, its API on `port`; start() again after stop() or kill()."""

    def __init__(self, root: Path, tls: tuple[Path, Path] | None = None, time_scale: str = "40") -> None:
        self.root, self.state, self.port, self.time_scale = root, root / "state", free_port(), time_scale
        self.socket = self.state / "goniod.sock"
        tokens = root / "tokens.toml"
        tokens.write_text(
            "".join(f'[[token]]\nname = "{r}"\nrole = "{r}"\nsecret = "{s}"\n' for r, s in TOKENS.items())
        )
        tokens.chmod(0o600)
        tls_keys = f'tls_cert = "{tls[0]}"\ntls_key = "{tls[1]}"\n' if tls else ""
        self.config = root / "goniod.toml"
        self.config.write_text(f'[api]\ntokens_file = "{tokens}"\n{tls_keys}')
        self.scheme = "https" if tls else "http"
        self.proc: subprocess.Popen | None = None
        self.first_line = ""

    @property
    def url(self) -> str:
        return f"{self.scheme}://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [GONIOD, "--sim", "--config", str(self.config), "--state-dir", str(self.state), "--api-port",
             str(self.port), "--time-scale", self.time_scale, "--fit-atlas", "32", "--log-level", "warn"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.first_line = self.proc.stdout.readline()  # once its listeners are bound
        if "API on" not in self.first_line:
            self.stop(signal.SIGKILL)
            raise AssertionError(f"goniod did not start: {self.first_line!r}")

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None


@pytest.fixture
def goniod():
    with tempfile.TemporaryDirectory(prefix="gonio-py-") as d:
        g = Goniod(Path(d))
        g.start()
        yield g
        g.stop()


@pytest.fixture
def pki():
    """A CA and a server certificate for 127.0.0.1 it signs; another CA that signed nothing."""
    with tempfile.TemporaryDirectory(prefix="gonio-pki-") as d:
        d = Path(d)

        def run(*args: str) -> None:
            subprocess.run([OPENSSL, *args], check=True, capture_output=True)

        for name in ("ca", "other", "server"):
            run("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", str(d / f"{name}.key"))
            (d / f"{name}.key").chmod(0o600)
        for name in ("ca", "other"):
            run("req", "-x509", "-new", "-key", str(d / f"{name}.key"), "-out", str(d / f"{name}.pem"), "-days", "2",
                "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE",
                "-addext", "keyUsage=critical,keyCertSign,cRLSign")
        run("req", "-new", "-key", str(d / "server.key"), "-out", str(d / "server.csr"), "-subj", "/CN=goniod")
        (d / "server.ext").write_text("subjectAltName=IP:127.0.0.1\nextendedKeyUsage=serverAuth\n")
        run("x509", "-req", "-in", str(d / "server.csr"), "-CA", str(d / "ca.pem"), "-CAkey", str(d / "ca.key"),
            "-CAcreateserial", "-out", str(d / "server.pem"), "-days", "2", "-extfile", str(d / "server.ext"))
        yield d
