"""A client of goniod's HTTP API (daemon/api/openapi.json is the contract), over TCP, TLS or
the Unix socket, on Python's standard library alone."""

from __future__ import annotations

import http.client
import json
import os
import socket as _socket
import ssl
import time
import urllib.parse
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from .errors import GonioError, Unreachable, error_for
from .png import decode_png

ROUTES: dict[tuple[str, str], str] = {}  # (method, path as the OpenAPI document names it) -> method name


def route(*routes: tuple[str, str]) -> Callable:
    """Marks a method as the client of these routes (tests check that every route has one)."""

    def mark(fn: Callable) -> Callable:
        for r in routes:
            ROUTES[r] = fn.__name__
        fn.routes = routes
        return fn

    return mark


@dataclass
class Reply:
    status: int
    headers: dict[str, str]
    body: bytes

    def json(self) -> Any:
        return json.loads(self.body)


@dataclass
class Event:
    """One event of goniod's stream: its id, its type (snapshot, scan, view_planned, view_moving,
    view_captured, view, fault, rig, estop) and its data."""

    id: int
    type: str
    data: Any = field(default=None)


class _UnixConnection(http.client.HTTPConnection):
    def __init__(self, path: str, timeout: float) -> None:
        super().__init__("localhost", timeout=timeout)
        self._path = path

    def connect(self) -> None:
        s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
        s.settimeout(self.timeout)
        try:
            s.connect(self._path)
        except OSError:
            s.close()
            raise
        self.sock = s


class Client:
    """goniod's API. `url`: http://host:port or https://host:port (the certificate and its name
    verified against `ca_file`, else the system's CAs); or `socket`: the Unix socket's path (no
    token needed). `token` (or `token_file`): the bearer token; without one, GETs work and
    calls that change something are refused (Unauthorized); a token is not sent over plain
    HTTP off loopback unless `insecure_plaintext`. Every refusal raises a GonioError subclass
    carrying goniod's code and message; no answer raises Unreachable."""

    def __init__(
        self,
        url: str = "http://127.0.0.1:7341",
        token: str | None = None,
        *,
        socket: str | os.PathLike | None = None,
        ca_file: str | os.PathLike | None = None,
        token_file: str | os.PathLike | None = None,
        timeout: float = 30.0,
        insecure_plaintext: bool = False,
    ) -> None:
        self.timeout = timeout
        self.socket = str(socket) if socket else None
        self.token = token
        if token is None and token_file is not None:
            self.token = Path(token_file).read_text().splitlines()[0].strip()
        u = urllib.parse.urlsplit(url)
        if not self.socket and u.scheme not in ("http", "https"):
            raise ValueError(f"url {url!r}: must be http://host:port or https://host:port")
        self.host = u.hostname or "127.0.0.1"
        self.port = u.port or 7341
        self.tls = u.scheme == "https" and not self.socket
        if self.token and not self.socket and not self.tls and not insecure_plaintext and not _loopback(self.host):
            raise ValueError(
                f"the token would cross the network to {self.host} in plain text: use https:// (ca_file=...), "
                "or say insecure_plaintext=True"
            )
        self._ssl = None
        if self.tls:
            self._ssl = ssl.create_default_context(cafile=str(ca_file) if ca_file else None)
            self._ssl.minimum_version = ssl.TLSVersion.TLSv1_2

    def __repr__(self) -> str:
        return f"Client({self.where()!r})"

    def where(self) -> str:
        return self.socket or f"{'https' if self.tls else 'http'}://{self.host}:{self.port}"

    # --- transport ---------------------------------------------------------------------------

    def _connection(self, timeout: float | None = None) -> http.client.HTTPConnection:
        t = self.timeout if timeout is None else timeout
        if self.socket:
            return _UnixConnection(self.socket, t)
        if self.tls:
            return http.client.HTTPSConnection(self.host, self.port, timeout=t, context=self._ssl)
        return http.client.HTTPConnection(self.host, self.port, timeout=t)

    def _headers(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        h = {"Accept": "application/json"}
        if self.token:
            h["Authorization"] = f"Bearer {self.token}"
        h.update(extra or {})
        return h

    def request(
        self,
        method: str,
        path: str,
        body: bytes | str | None = None,
        content_type: str = "application/json",
        headers: dict[str, str] | None = None,
    ) -> Reply:
        """One call; its reply whatever the status (`call` raises on a refusal)."""
        data = body.encode() if isinstance(body, str) else body
        h = self._headers(headers)
        if data is not None:
            h["Content-Type"] = content_type
        conn = self._connection()
        try:
            conn.request(method, path, body=data, headers=h)
            r = conn.getresponse()
            return Reply(r.status, {k.lower(): v for k, v in r.getheaders()}, r.read())
        except ssl.SSLCertVerificationError as e:
            raise Unreachable(f"goniod at {self.where()}: its certificate is refused: {e.verify_message}") from e
        except (OSError, http.client.HTTPException) as e:
            raise Unreachable(f"no answer from goniod at {self.where()}: {e}") from e
        finally:
            conn.close()

    def call(self, method: str, path: str, body: Any = None, **kw: Any) -> Reply:
        """A call whose refusal raises; a dict body is sent as JSON."""
        if isinstance(body, (dict, list)):
            body = json.dumps(body)
        r = self.request(method, path, body, **kw)
        if r.status >= 400:
            raise error_for(r.status, r.body)
        return r

    def _json(self, method: str, path: str, body: Any = None, **kw: Any) -> Any:
        return self.call(method, path, body, **kw).json()

    @staticmethod
    def _key(idempotency_key: str | None) -> dict[str, str]:
        return {"Idempotency-Key": idempotency_key} if idempotency_key else {}

    # --- goniod ------------------------------------------------------------------------------

    @route(("GET", "/"), ("GET", "/dashboard.js"), ("GET", "/dashboard.css"))
    def dashboard(self, file: str = "") -> str:
        """The dashboard: a page that shows the scans, the running scan's progress, its views on a
        sphere, the planner's uncertainty on the object, the rank over the views, the last frame and
        the rig, kept current by the event stream. `file`: "" (the page), "dashboard.js" (the
        dashboard's script) or "dashboard.css" (the dashboard's style sheet)."""
        return self.call("GET", "/" + file).body.decode()

    @route(("GET", "/v1/status"))
    def status(self) -> dict:
        """The daemon, the rig's axes and the active and queued scans."""
        return self._json("GET", "/v1/status")

    @route(("GET", "/v1/openapi.json"))
    def openapi(self) -> dict:
        """This document (the API's OpenAPI 3.1 contract)."""
        return self._json("GET", "/v1/openapi.json")

    # --- the rig -----------------------------------------------------------------------------

    @route(("POST", "/v1/rig/home"))
    def home(self) -> dict:
        """Home the gantry."""
        return self._json("POST", "/v1/rig/home")

    @route(("POST", "/v1/rig/jog"))
    def jog(self, axis: str, degrees: float) -> dict:
        """Jog one axis by an angle."""
        return self._json("POST", "/v1/rig/jog", {"axis": axis, "degrees": degrees})

    @route(("POST", "/v1/rig/move"))
    def move(self, camera: tuple[float, float, float], light: tuple[float, float, float]) -> dict:
        """Move the camera and light along two directions from the object's centre."""
        return self._json("POST", "/v1/rig/move", {"camera": list(camera), "light": list(light)})

    @route(("POST", "/v1/rig/capture"))
    def capture(
        self, exposure_ms: float = 0, hdr_frames: int = 5, hdr_step: float = 4.0, dark_frames: bool = True
    ) -> dict:
        """An HDR capture at the present pose."""
        body = {"exposure_ms": exposure_ms, "hdr_frames": hdr_frames, "hdr_step": hdr_step, "dark_frames": dark_frames}
        return self._json("POST", "/v1/rig/capture", body)

    @route(("POST", "/v1/rig/estop"))
    def estop(self) -> dict:
        """E-stop: stops every axis, at any time."""
        return self._json("POST", "/v1/rig/estop")

    @route(("POST", "/v1/rig/clear"))
    def clear(self) -> dict:
        """Clear faults and the e-stop."""
        return self._json("POST", "/v1/rig/clear")

    # --- scans -------------------------------------------------------------------------------

    @route(("POST", "/v1/scans"))
    def create_scan(
        self, spec: str | os.PathLike, mesh: str | os.PathLike | None = None, idempotency_key: str | None = None
    ) -> dict:
        """Create a scan from a scan spec (TOML, config/scan.toml): its mesh a file from [api]
        mesh_dirs, or uploaded with it. `spec`: the TOML text, or a path to it; `mesh`: a file to
        upload with it (the spec's [object] mesh names its file name). `idempotency_key`: the same
        key again (a retry after a lost reply) answers the first call's reply and creates nothing."""
        is_file = isinstance(spec, os.PathLike) or ("\n" not in spec and os.path.isfile(spec))
        text = Path(os.fspath(spec)).read_text() if is_file else str(spec)
        headers = self._key(idempotency_key)
        if mesh is None:
            return self._json("POST", "/v1/scans", text, content_type="application/toml", headers=headers)
        boundary = "gonio-" + uuid.uuid4().hex
        m = Path(mesh)
        parts = [
            f'--{boundary}\r\nContent-Disposition: form-data; name="spec"\r\nContent-Type: application/toml\r\n\r\n'.encode()
            + text.encode()
            + b"\r\n",
            f'--{boundary}\r\nContent-Disposition: form-data; name="mesh"; filename="{m.name}"\r\n'
            f"Content-Type: application/octet-stream\r\n\r\n".encode()
            + m.read_bytes()
            + b"\r\n",
            f"--{boundary}--\r\n".encode(),
        ]
        return self._json(
            "POST", "/v1/scans", b"".join(parts), content_type=f"multipart/form-data; boundary={boundary}", headers=headers
        )

    @route(("GET", "/v1/scans"))
    def scans(self) -> list[dict]:
        """Every scan."""
        return self._json("GET", "/v1/scans")["scans"]

    @route(("GET", "/v1/scans/{id}"))
    def scan(self, id: str) -> dict:
        """One scan."""
        return self._json("GET", f"/v1/scans/{_q(id)}")

    @route(("DELETE", "/v1/scans/{id}"))
    def delete(self, id: str) -> dict:
        """Remove a scan and its files (not while queued or running)."""
        return self._json("DELETE", f"/v1/scans/{_q(id)}")

    @route(("POST", "/v1/scans/{id}/validate"))
    def validate(self, id: str) -> dict:
        """Check the object, options and views against the rig; predict the time. An invalid scan
        raises BadRequest (422) whose body holds the problems."""
        return self._json("POST", f"/v1/scans/{_q(id)}/validate")

    @route(("POST", "/v1/scans/{id}/start"))
    def start(self, id: str, idempotency_key: str | None = None) -> dict:
        """Queue a validated (or created: validated first) scan."""
        return self._json("POST", f"/v1/scans/{_q(id)}/start", headers=self._key(idempotency_key))

    @route(("POST", "/v1/scans/{id}/pause"))
    def pause(self, id: str) -> dict:
        """Pause after the view in flight."""
        return self._json("POST", f"/v1/scans/{_q(id)}/pause")

    @route(("POST", "/v1/scans/{id}/resume"))
    def resume(self, id: str) -> dict:
        """Queue a paused scan again."""
        return self._json("POST", f"/v1/scans/{_q(id)}/resume")

    @route(("POST", "/v1/scans/{id}/abort"))
    def abort(self, id: str, idempotency_key: str | None = None) -> dict:
        """End the scan, keeping its committed views."""
        return self._json("POST", f"/v1/scans/{_q(id)}/abort", headers=self._key(idempotency_key))

    @route(("GET", "/v1/scans/{id}/views"))
    def views(self, id: str) -> list[dict]:
        """The scan's committed views and their records."""
        return self._json("GET", f"/v1/scans/{_q(id)}/views")["views"]

    @route(("GET", "/v1/scans/{id}/surface"))
    def surface(self, id: str) -> dict:
        """The planner's uncertainty on the object's mesh after the newest committed view: the mesh
        (normalised to its bounding sphere) and per triangle the lowest rank of its points and the
        mean log10 ||CoV|| (None below full rank)."""
        return self._json("GET", f"/v1/scans/{_q(id)}/surface")

    @route(("GET", "/v1/scans/{id}/views/{n}/frame.png"), ("GET", "/v1/scans/{id}/views/{n}/frame.exr"))
    def frame(self, id: str, n: int, kind: str = "png", as_array: bool | None = None) -> Any:
        """The middle frame of the view's HDR bracket (16-bit PNG), or with kind="exr" the view's HDR
        radiance (OpenEXR), as bytes. A PNG comes as a numpy array (height x width [x channels])
        where numpy is installed (as_array None or True), else as bytes."""
        if kind not in ("png", "exr"):
            raise ValueError(f"kind {kind!r}: png or exr")
        data = self.call("GET", f"/v1/scans/{_q(id)}/views/{int(n)}/frame.{kind}").body
        return _as_array(data) if kind == "png" and as_array is not False else data

    @route(("GET", "/v1/scans/{id}/maps/uncertainty.png"), ("GET", "/v1/scans/{id}/maps/rank.png"))
    def map(self, id: str, name: str = "uncertainty", as_array: bool | None = None) -> Any:
        """The fitted texels' uncertainty on the atlas: log10 ||CoV|| (jet), black below full rank
        (name "uncertainty"); or each texel's rank on the atlas (grey, 0 to 4 darkest to lightest;
        name "rank"). As an array where numpy is installed, else PNG bytes."""
        if name not in ("uncertainty", "rank"):
            raise ValueError(f"name {name!r}: uncertainty or rank")
        data = self.call("GET", f"/v1/scans/{_q(id)}/maps/{name}.png").body
        return _as_array(data) if as_array is not False else data

    @route(("GET", "/v1/scans/{id}/fit/{file}"))
    def fit_file(self, id: str, file: str) -> Any:
        """A result of the scan's fit: svbrdf.exr, diffuse.png, object.obj, object.mtl, report.json
        or report.png. report.json as a dict; the rest as bytes."""
        r = self.call("GET", f"/v1/scans/{_q(id)}/fit/{_q(file)}")
        return r.json() if file.endswith(".json") else r.body

    @route(("GET", "/v1/audit"))
    def audit(
        self,
        since: float | None = None,
        until: float | None = None,
        route: str | None = None,
        limit: int | None = None,
    ) -> Iterator[dict]:
        """The audit trail: every POST and DELETE, who made it, from where, with what, and how it
        ended; newest first, every page followed (an admin's token)."""
        q = {k: v for k, v in {"since": since, "until": until, "route": route, "limit": limit}.items() if v is not None}
        path: str | None = "/v1/audit" + ("?" + urllib.parse.urlencode(q) if q else "")
        while path:
            page = self._json("GET", path)
            yield from page["entries"]
            path = page["next"]

    # --- events ------------------------------------------------------------------------------

    @route(("GET", "/v1/events"))
    def events(
        self, last_event_id: int | str | None = None, reconnect: bool = True, retry_s: float = 0.5, give_up_s: float = 60
    ) -> Iterator[Event]:
        """The event stream (Server-Sent Events): a snapshot first, then scan, view_planned,
        view_moving, view_captured, view (committed), fault, rig and estop events, each with an id.
        Where the connection ends (goniod restarted), it reconnects with Last-Event-ID and goes on:
        each event is yielded once; events goniod no longer holds come as a snapshot whose data
        says "gap": true. Gives up (Unreachable) after `give_up_s` without an answer."""
        last = str(last_event_id) if last_event_id is not None else None
        down_since: float | None = None  # since when no event has come
        while True:
            why = "the stream ended"
            try:
                conn = self._connection(timeout=max(self.timeout, 30.0))
                h = self._headers({"Accept": "text/event-stream"})
                if last is not None:
                    h["Last-Event-ID"] = last
                conn.request("GET", "/v1/events", headers=h)
                r = conn.getresponse()
                if r.status != 200:
                    body = r.read()
                    conn.close()
                    err = error_for(r.status, body)
                    if r.status not in (502, 503, 504) or not reconnect:
                        raise err
                    why = str(err)  # too many streams, goniod stopping: it may take this one later
                else:
                    for e in _sse(r):
                        if last is not None and e.id and e.type != "snapshot" and e.id <= int(last):
                            continue  # already yielded before a reconnection
                        if e.id:
                            last = str(e.id)
                        down_since = None
                        yield e
                    conn.close()
            except ssl.SSLCertVerificationError as e:
                raise Unreachable(f"goniod at {self.where()}: its certificate is refused: {e.verify_message}") from e
            except (OSError, http.client.HTTPException) as e:
                why = str(e)
            if not reconnect:
                raise Unreachable(f"the event stream from goniod at {self.where()} ended: {why}")
            now = time.monotonic()
            down_since = down_since or now
            if now - down_since > give_up_s:
                raise Unreachable(f"no event from goniod at {self.where()} for {give_up_s:.0f} s: {why}")
            time.sleep(retry_s)


def _sse(response: http.client.HTTPResponse) -> Iterator[Event]:
    """Events of a text/event-stream (the WHATWG rules goniod's stream needs)."""
    ident, kind, data = "", "message", []
    while True:
        raw = response.readline()
        if not raw:
            return
        line = raw.decode("utf-8", "replace").rstrip("\r\n")
        if not line:
            if data or ident:
                text = "\n".join(data)
                try:
                    payload = json.loads(text) if text else None
                except ValueError:
                    payload = text
                yield Event(int(ident) if ident.isdigit() else 0, kind, payload)
            ident, kind, data = "", "message", []
            continue
        if line.startswith(":"):
            continue
        name, _, value = line.partition(":")
        value = value[1:] if value.startswith(" ") else value
        if name == "id":
            ident = value
        elif name == "event":
            kind = value
        elif name == "data":
            data.append(value)


def _loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _q(segment: str) -> str:
    return urllib.parse.quote(str(segment), safe="")


def _as_array(png: bytes) -> Any:
    try:
        import numpy  # noqa: F401
    except ImportError:
        return png
    return decode_png(png)
