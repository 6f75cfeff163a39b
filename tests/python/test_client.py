"""gonio_client against goniod --sim as a process: every route through the client over TCP and
the socket, typed errors with goniod's messages, the event stream through a restart, the
Idempotency-Key across a restart, TLS, and the flyer driving a scan."""

from __future__ import annotations

import inspect
import json
import re
import tempfile
import threading
import uuid
from pathlib import Path

import pytest

from conftest import SOURCE, TOKENS, Goniod, spec
from gonio_client import (BadRequest, Client, Conflict, Forbidden, NotFound, ScanFlyer, Status, Unauthorized,
                          Unreachable)
from gonio_client.client import ROUTES

OPENAPI = json.loads((SOURCE / "daemon" / "api" / "openapi.json").read_text())


def words(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip().lower()


def test_every_route_has_a_method_whose_docstring_is_the_documents():
    documented = {(m.upper(), p): op for p, ops in OPENAPI["paths"].items() for m, op in ops.items()}
    assert set(ROUTES) == set(documented), "routes without a method, or methods of no route"
    for (method, path), name in ROUTES.items():
        doc = words(inspect.getdoc(getattr(Client, name)) or "")
        summary = words(documented[(method, path)]["summary"])
        head = summary.split(":")[0][:60]  # the summary's opening, before its details
        assert head in doc, f"{name}: its docstring does not give '{head}' ({method} {path})"


def wait_state(events, scan_id: str, state: str) -> None:
    """Reads the stream until `scan_id` reaches `state`."""
    for e in events:
        if e.type == "scan" and e.data["id"] == scan_id and e.data["state"] == state:
            return
        if e.type == "snapshot" and any(x["id"] == scan_id and x["state"] == state for x in e.data["scans"]):
            return
    raise AssertionError(f"the stream ended before {scan_id} was {state}")


def clients(g: Goniod) -> dict[str, Client]:
    return {"tcp": Client(g.url, token=TOKENS["admin"]), "socket": Client(socket=g.socket)}


@pytest.mark.parametrize("transport", ["tcp", "socket"])
def test_every_route_through_the_client(goniod, transport):
    c = clients(goniod)[transport]
    assert "<html" in c.dashboard()
    assert "function" in c.dashboard("dashboard.js")
    assert "{" in c.dashboard("dashboard.css")
    assert c.status()["daemon"]["name"] == "goniod"
    assert c.openapi()["openapi"] == "3.1.0"
    assert c.home()["action"] == "home"
    assert c.jog("turntable", 5)["degrees"] == 5
    assert c.move((0, 0.5, 1), (0.5, 0, 1))["action"] == "move"
    cap = c.capture(hdr_frames=1, dark_frames=False)
    assert cap["width"] > 0 and cap["valid_fraction"] > 0
    assert c.estop()["action"] == "estop"
    assert c.clear()["action"] == "clear"

    s = c.create_scan(spec(3))
    assert s["state"] == "created" and s["views_total"] == 3
    assert c.validate(s["id"])["ok"]
    assert any(x["id"] == s["id"] for x in c.scans())
    events = c.events()
    assert next(events).type == "snapshot"
    assert c.start(s["id"])["state"] in ("queued", "running")
    committed = []
    for e in events:
        if e.type == "view" and e.data["scan"] == s["id"]:
            committed.append(e.data["index"])
        if e.type == "scan" and e.data["id"] == s["id"] and e.data["state"] == "completed":
            break
    assert committed == [0, 1, 2]
    assert c.scan(s["id"])["state"] == "completed"
    views = c.views(s["id"])
    assert [v["index"] for v in views] == [0, 1, 2]
    assert len(views[0]["record"]["camera"]) == 3
    png = c.frame(s["id"], 2, as_array=False)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    exr = c.frame(s["id"], 2, kind="exr")
    assert exr[:4] == b"\x76\x2f\x31\x01"  # OpenEXR's magic number
    surface = c.surface(s["id"])
    assert len(surface["rank"]) == len(surface["triangles"]) // 3
    report = c.fit_file(s["id"], "report.json")
    assert [v["view"] for v in report["views"]] == [0, 1, 2] and report["atlas"] == 32
    assert c.fit_file(s["id"], "object.obj").startswith(b"# ")
    assert c.map(s["id"], "rank", as_array=False)[:4] == b"\x89PNG"
    with pytest.raises(Conflict, match="is completed: only a running or queued scan pauses"):
        c.pause(s["id"])

    t = c.create_scan(spec(6, seed=2))
    c.start(t["id"])
    c.pause(t["id"])
    wait_state(events, t["id"], "paused")  # after the view in flight
    c.resume(t["id"])
    c.abort(t["id"])
    wait_state(events, t["id"], "aborted")
    with pytest.raises(Conflict, match="is aborted: only a paused scan resumes"):
        c.resume(t["id"])
    assert c.delete(t["id"])["deleted"] == t["id"]
    with pytest.raises(NotFound, match=f"there is no scan '{t['id']}'"):
        c.scan(t["id"])
    audit = list(c.audit(limit=5))
    assert audit[0]["route"] == "/v1/scans/{id}" and audit[0]["method"] == "DELETE"
    assert len(audit) > 15  # every page followed


CUBE = "".join(f"v {x} {y} {z}\n" for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)) + (
    "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n")


def test_a_scan_from_a_spec_file_with_its_mesh_uploaded(goniod, tmp_path):
    c = Client(goniod.url, token=TOKENS["operator"])
    mesh = tmp_path / "cube.obj"
    mesh.write_text(CUBE)
    spec_file = tmp_path / "scan.toml"
    spec_file.write_text(spec(2).replace('mesh = "torus"', 'mesh = "cube.obj"'))
    key = str(uuid.uuid4())
    s = c.create_scan(spec_file, mesh=mesh, idempotency_key=key)
    assert s["state"] == "created"
    assert c.validate(s["id"])["ok"]
    # Retried (another multipart boundary, the same parts): the same scan; other parts: refused.
    assert c.create_scan(spec_file, mesh=mesh, idempotency_key=key)["id"] == s["id"]
    with pytest.raises(BadRequest, match="was given with another request"):
        c.create_scan(spec(3).replace('mesh = "torus"', 'mesh = "cube.obj"'), mesh=mesh, idempotency_key=key)
    assert len(c.scans()) == 1
    broken = tmp_path / "broken.obj"
    broken.write_text("v 0 0 0\nf 1 2 3\n")
    with pytest.raises(BadRequest, match="broken.obj") as e:
        c.create_scan(spec(2).replace('mesh = "torus"', 'mesh = "broken.obj"'), mesh=broken)
    assert e.value.status == 422 and e.value.code == "bad_mesh"


def test_frames_as_arrays_match_another_decoder(goniod):
    np = pytest.importorskip("numpy")
    image = pytest.importorskip("matplotlib.image")
    c = Client(socket=goniod.socket)
    s = c.create_scan(spec(2))
    events = c.events()
    next(events)  # connected (the snapshot) before the start: no state change is missed
    c.start(s["id"])
    wait_state(events, s["id"], "completed")
    for png in (c.frame(s["id"], 1, as_array=False), c.map(s["id"], "rank", as_array=False),
                c.map(s["id"], "uncertainty", as_array=False)):
        ours = c.frame.__globals__["decode_png"](png)
        with tempfile.NamedTemporaryFile(suffix=".png") as f:
            f.write(png)
            f.flush()
            theirs = image.imread(f.name)  # floats in [0, 1]
        scale = 65535.0 if ours.dtype == np.uint16 else 255.0
        assert ours.shape[:2] == theirs.shape[:2]
        assert np.abs(ours / scale - theirs.reshape(ours.shape)).max() < 1e-6


def test_refusals_are_typed_with_goniods_messages(goniod):
    with pytest.raises(Unauthorized, match="the bearer token is wrong"):
        Client(goniod.url, token="not-a-token-of-this-goniod-0123456789abcdef").status()
    with pytest.raises(Unauthorized, match="needs the header 'Authorization: Bearer <token>'"):
        Client(goniod.url).home()
    with pytest.raises(Forbidden, match="needs the role admin or higher; the token 'operator' is an operator"):
        Client(goniod.url, token=TOKENS["operator"]).delete("scan-0001")
    c = Client(goniod.url, token=TOKENS["operator"])
    with pytest.raises(BadRequest, match=r"request:\d+: .*budget\.views") as e:
        c.create_scan(spec(3).replace("views = 3", "views = 0"))
    assert e.value.status == 400 and e.value.code == "bad_spec"
    with pytest.raises(Conflict, match="the rig has no axis 'no-such-axis'"):
        c.jog("no-such-axis", 1)
    port = goniod.port
    goniod.stop()
    with pytest.raises(Unreachable, match=f"no answer from goniod at http://127.0.0.1:{port}"):
        Client(f"http://127.0.0.1:{port}").status()
    with pytest.raises(ValueError, match="must be http://host:port or https://host:port"):
        Client("ftp://127.0.0.1:1")
    with pytest.raises(ValueError, match="the token would cross the network to 192.0.2.1 in plain text"):
        Client("http://192.0.2.1:7341", token=TOKENS["operator"])


def test_the_event_iterator_goes_on_through_a_restart_with_each_event_once(goniod):
    c = Client(goniod.url, token=TOKENS["operator"])
    seen, last = [], {}
    connected, restarted, ended = threading.Event(), threading.Event(), threading.Event()

    def follow():
        for e in c.events(give_up_s=60):
            seen.append(e)
            connected.set()
            if e.type == "snapshot" and e.data.get("gap"):
                restarted.set()
            if e.type == "scan" and e.data["state"] == "completed" and e.data["id"] == last.get("id"):
                ended.set()
                return

    t = threading.Thread(target=follow, daemon=True)
    t.start()
    assert connected.wait(30), "the iterator never connected"
    first = c.create_scan(spec(2))
    c.start(first["id"])
    goniod.stop()
    goniod.start()
    second = c.create_scan(spec(2, seed=3))
    last["id"] = second["id"]
    c.start(second["id"])  # queued behind the first, which goes on after the restart
    assert ended.wait(120), f"the iterator did not follow the restarted goniod: {[(e.id, e.type) for e in seen]}"
    ids = [e.id for e in seen]
    assert ids == sorted(ids) and len(ids) == len(set(ids)), "an event twice, or out of order"
    assert sum(e.type == "snapshot" and e.data.get("gap") for e in seen) == 1
    views = [e.data["index"] for e in seen if e.type == "view" and e.data["scan"] == second["id"]]
    assert views == [0, 1]


def test_the_same_idempotency_key_creates_one_scan_even_across_a_restart(goniod):
    c = Client(goniod.url, token=TOKENS["operator"])
    key = str(uuid.uuid4())
    a = c.create_scan(spec(3), idempotency_key=key)
    r = c.request("POST", "/v1/scans", spec(3), "application/toml",
                  headers={"Idempotency-Key": key, "Authorization": f"Bearer {TOKENS['operator']}"})
    assert r.status == 201 and r.headers.get("idempotent-replayed") == "true"
    assert r.json()["id"] == a["id"] and r.headers["location"] == f"/v1/scans/{a['id']}"
    goniod.stop()
    goniod.start()
    b = c.create_scan(spec(3), idempotency_key=key)
    assert b["id"] == a["id"]
    assert len(c.scans()) == 1
    with pytest.raises(BadRequest, match="was given with another request") as e:
        c.create_scan(spec(4), idempotency_key=key)
    assert e.value.status == 422 and e.value.code == "idempotency_key_reused"
    start_key = str(uuid.uuid4())
    assert c.start(a["id"], idempotency_key=start_key)["state"] in ("queued", "running")
    assert c.start(a["id"], idempotency_key=start_key)["state"] in ("queued", "running")  # the first reply again
    with pytest.raises(Conflict, match="only a validated scan starts"):
        c.start(a["id"])  # without the key: done twice, refused
    with pytest.raises(BadRequest, match="Idempotency-Key: POST /v1/rig/home takes none"):
        c.call("POST", "/v1/rig/home", headers={"Idempotency-Key": "k"})


def test_over_tls_the_certificate_and_its_name_are_checked(pki):
    with tempfile.TemporaryDirectory(prefix="gonio-py-") as d:
        g = Goniod(Path(d), tls=(pki / "server.pem", pki / "server.key"))
        g.start()
        try:
            c = Client(g.url, token=TOKENS["operator"], ca_file=pki / "ca.pem")
            assert c.status()["daemon"]["api"] == "v1"
            s = c.create_scan(spec(2))
            events = c.events()
            next(events)
            c.start(s["id"])
            wait_state(events, s["id"], "completed")
            assert len(c.views(s["id"])) == 2
            with pytest.raises(Unreachable, match="certificate is refused: unable to get local issuer certificate"):
                Client(g.url, ca_file=pki / "other.pem").status()
            with pytest.raises(Unreachable, match="certificate is refused: Hostname mismatch"):
                Client(f"https://localhost:{g.port}", ca_file=pki / "ca.pem").status()
            with pytest.raises(Unreachable):
                Client(f"http://127.0.0.1:{g.port}").status()  # plain HTTP to the TLS port: no answer
        finally:
            g.stop()


def test_the_flyer_runs_a_scan_with_an_event_document_per_committed_view(goniod):
    c = Client(goniod.url, token=TOKENS["operator"])
    flyer = ScanFlyer(c, spec(4))
    kicked = flyer.kickoff()
    kicked.wait(30)
    assert kicked.done and kicked.success
    done = flyer.complete()
    called = []
    done.add_callback(lambda st: called.append(st.success))
    done.wait(120)
    assert done.success and called == [True]
    described = flyer.describe_collect()
    docs = list(flyer.collect())
    assert list(flyer.collect()) == []  # each view once
    journal = c.views(flyer.scan_id)
    assert [d["data"]["gonio_view"] for d in docs] == [v["index"] for v in journal] == [0, 1, 2, 3]
    for d, v in zip(docs, journal):
        assert set(d["data"]) == set(described["gonio"])
        assert d["data"]["gonio_camera"] == v["record"]["camera"]
        assert d["data"]["gonio_light"] == v["record"]["light"]
        assert set(d["timestamps"]) == set(d["data"])
    # Run again (a second plan, a rewind): a scan of its own, a fresh completion.
    first_scan = flyer.scan_id
    flyer.kickoff().wait(30)
    assert flyer.scan_id != first_scan
    flyer.complete().wait(120)
    assert [d["data"]["gonio_view"] for d in flyer.collect()] == [0, 1, 2, 3]
    flyer.pause()  # the RunEngine pauses every object: an ended scan has nothing to pause
    flyer.resume()
    late = Status()
    late.set_finished()
    got = []
    late.add_callback(lambda st: got.append(st.done))
    assert got == [True]  # a callback added once done runs at once


def test_a_stopped_flyer_fails_its_completion(goniod):
    c = Client(goniod.url, token=TOKENS["operator"])
    flyer = ScanFlyer(c, spec(12))
    flyer.kickoff().wait(30)
    flyer.stop()
    with pytest.raises(RuntimeError, match="stopped"):
        flyer.complete().wait(30)
    wait_state(c.events(), flyer.scan_id, "aborted")  # after the view in flight
    assert len(c.views(flyer.scan_id)) < 12
