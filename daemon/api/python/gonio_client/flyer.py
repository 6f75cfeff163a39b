"""A planned scan as a Bluesky flyer: kickoff() starts it, complete() finishes when it ends,
collect() gives one event document per committed view. Written to the flyer protocol without
importing ophyd or bluesky (Debian packages neither): Status is duck-typed as ophyd's."""

from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable, Iterator

from .client import Client
from .errors import Conflict, GonioError, NotFound

_ENDED = ("completed", "aborted", "failed")


class Status:
    """A status object as ophyd's: done and success once finished, callbacks run once done (at
    once where added after), wait() blocks until then and raises the failure."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._callbacks: list[Callable[[Status], None]] = []
        self.done = False
        self.success = False
        self._exception: BaseException | None = None

    def set_finished(self) -> None:
        self._finish(True, None)

    def set_exception(self, exc: BaseException) -> None:
        self._finish(False, exc)

    def _finish(self, success: bool, exc: BaseException | None) -> None:
        with self._lock:
            if self.done:
                return
            self.done, self.success, self._exception = True, success, exc
            callbacks, self._callbacks = self._callbacks, []
        self._event.set()
        for cb in callbacks:
            cb(self)

    def add_callback(self, callback: Callable[[Status], None]) -> None:
        with self._lock:
            if not self.done:
                self._callbacks.append(callback)
                return
        callback(self)

    @property
    def callbacks(self) -> list[Callable[[Status], None]]:
        return list(self._callbacks)

    def exception(self, timeout: float | None = None) -> BaseException | None:
        self._event.wait(timeout)
        return self._exception

    def wait(self, timeout: float | None = None) -> None:
        if not self._event.wait(timeout):
            raise TimeoutError(f"not done within {timeout} s")
        if self._exception is not None:
            raise self._exception

    def __repr__(self) -> str:
        return f"Status(done={self.done}, success={self.success})"


class ScanFlyer:
    """A goniod scan as a flyer. `spec`: the scan's TOML (text or path), created at kickoff
    (with `mesh` uploaded where given); or `scan_id`: an existing scan. complete() is done when
    the scan completes, and fails where it ends aborted or failed (or is stopped)."""

    def __init__(
        self,
        client: Client,
        spec: str | os.PathLike | None = None,
        *,
        scan_id: str | None = None,
        mesh: str | os.PathLike | None = None,
        name: str = "gonio",
    ) -> None:
        if (spec is None) == (scan_id is None):
            raise ValueError("give spec or scan_id, one of them")
        self.client, self.spec, self.mesh, self.name = client, spec, mesh, name
        self.scan_id = scan_id
        self.parent = None
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._reset()

    def _reset(self) -> None:
        """A fresh run: what an earlier kickoff left (its views, its status, its follower) goes."""
        if self._thread is not None:
            self._stop.set()
        self._views: list[dict] = []  # committed views not yet collected, in order
        self._seen: set[int] = set()  # every view index taken, collected or not
        self._complete = Status()
        self._stop = threading.Event()

    # --- the flyer protocol ------------------------------------------------------------------

    def kickoff(self) -> Status:
        """Creates (where given a spec) and starts the scan; done once goniod has queued it, its
        events followed from before the start so that no view is missed."""
        st = Status()
        self._reset()
        try:
            if self.spec is not None:  # each run its own scan
                self.scan_id = self.client.create_scan(self.spec, mesh=self.mesh)["id"]
            last = self.client.status()["daemon"]["last_event_id"]
            self.client.start(self.scan_id)
        except GonioError as e:
            st.set_exception(e)
            self._complete.set_exception(e)
            return st
        # Followed from before the start: no view of it is missed.
        self._thread = threading.Thread(target=self._follow, args=(last, self._stop, self._complete), daemon=True)
        self._thread.start()
        st.set_finished()
        return st

    def complete(self) -> Status:
        """Done when the scan completes; failed where it ends aborted or failed."""
        return self._complete

    def describe_collect(self) -> dict[str, dict[str, dict[str, Any]]]:
        """The one stream collect() fills: a document per committed view."""
        return {
            self.name: {
                f"{self.name}_view": {"source": "goniod", "dtype": "integer", "shape": []},
                f"{self.name}_camera": {"source": "goniod", "dtype": "array", "shape": [3]},
                f"{self.name}_light": {"source": "goniod", "dtype": "array", "shape": [3]},
                f"{self.name}_rank_fraction": {"source": "goniod", "dtype": "array", "shape": [5]},
                f"{self.name}_seen_fraction": {"source": "goniod", "dtype": "number", "shape": []},
                f"{self.name}_eta_s": {"source": "goniod", "dtype": "number", "shape": []},
            }
        }

    def collect(self) -> Iterator[dict[str, Any]]:
        """An event document per view committed since the last collect(), in view order."""
        with self._lock:
            views, self._views = self._views, []
        for v in views:
            n = self.name
            m = v.get("metrics", {})
            data = {
                f"{n}_view": v["index"],
                f"{n}_camera": v["camera"],
                f"{n}_light": v["light"],
                f"{n}_rank_fraction": m.get("rank_fraction", []),
                f"{n}_seen_fraction": m.get("seen_fraction", 0.0),
                f"{n}_eta_s": v.get("eta_s", 0.0),
            }
            t = v.get("time", time.time())
            yield {"time": t, "data": data, "timestamps": {k: t for k in data}}

    def pause(self) -> None:
        """Pauses the scan after the view in flight (the RunEngine pauses every object of a run:
        a scan not started or already ended has nothing to pause)."""
        if self.scan_id is None or self._complete.done:
            return
        try:
            self.client.pause(self.scan_id)
        except Conflict:
            pass  # not running: ended meanwhile, or paused already

    def resume(self) -> None:
        if self.scan_id is None or self._complete.done:
            return
        try:
            self.client.resume(self.scan_id)
        except Conflict:
            pass  # not paused: it went on or ended

    def stop(self, success: bool = False) -> None:
        """Aborts the scan (keeping its committed views); complete() then fails unless
        `success`. Raises where goniod cannot be told (the scan may still run)."""
        if self.scan_id is not None and not self._complete.done:
            try:
                self.client.abort(self.scan_id)
            except (Conflict, NotFound):
                pass  # already ended, or gone: nothing to stop
        self._stop.set()
        if success:
            self._complete.set_finished()
        else:
            self._complete.set_exception(RuntimeError(f"scan {self.scan_id} stopped"))

    # --- following the scan ------------------------------------------------------------------

    def _follow(self, last_event_id: int, stop: threading.Event, complete: Status) -> None:
        try:
            for e in self.client.events(last_event_id=last_event_id):
                if stop.is_set():
                    return
                if e.type == "view" and e.data.get("scan") == self.scan_id:
                    self._take(dict(e.data, time=time.time()))
                elif e.type == "scan" and e.data.get("id") == self.scan_id and e.data.get("state") in _ENDED:
                    self._end(e.data, complete)
                    return
                elif e.type == "snapshot" and e.data.get("gap"):  # missed events: from the journal
                    self._catch_up()
                    for s in e.data.get("scans", []):
                        if s.get("id") == self.scan_id and s.get("state") in _ENDED:
                            self._end(s, complete)
                            return
        except Exception as e:  # noqa: BLE001 - whatever ends the follower ends the run, said
            complete.set_exception(e)

    def _take(self, view: dict) -> None:
        with self._lock:
            if view["index"] in self._seen:
                return
            self._seen.add(view["index"])
            self._views.append(view)
            self._views.sort(key=lambda v: v["index"])

    def _end(self, scan: dict, complete: Status) -> None:
        if scan["state"] == "completed":
            self._catch_up()  # a view committed just before the end is in the journal
            complete.set_finished()
        else:
            complete.set_exception(RuntimeError(f"scan {self.scan_id} {scan['state']}: {scan.get('message', '')}"))

    def _catch_up(self) -> None:
        """The views the journal holds that no event brought (goniod restarted between)."""
        for v in self.client.views(self.scan_id):
            r = v["record"]
            self._take({"index": v["index"], "camera": r.get("camera"), "light": r.get("light"),
                        "metrics": r.get("metrics", {}), "time": time.time()})
