"""goniod's refusals as exceptions: each carries goniod's code and message."""

from __future__ import annotations


class GonioError(Exception):
    """A call goniod refused or failed, with its HTTP status and goniod's error code and message."""

    def __init__(self, status: int, code: str, message: str, body: dict | None = None) -> None:
        super().__init__(f"{code}: {message}" if code else message)
        self.status = status
        self.code = code
        self.message = message
        self.body = body or {}


class BadRequest(GonioError):
    """400, 405, 413, 422: the request was wrong (goniod's message names what)."""


class Unauthorized(GonioError):
    """401: no token, or a wrong one."""


class Forbidden(GonioError):
    """403: the token's role is too low (the message names the role needed), or goniod takes no such input."""


class NotFound(GonioError):
    """404: no such scan, view, file or route."""


class Conflict(GonioError):
    """409: the scan or the rig is in a state that does not allow the call."""


class ServerError(GonioError):
    """5xx: goniod failed, or the rig, its camera or its storage did."""


class Unreachable(GonioError):
    """No answer from goniod: nothing listens, the connection broke, a timeout, a certificate refused."""

    def __init__(self, message: str) -> None:
        super().__init__(0, "unreachable", message)


def error_for(status: int, body: bytes) -> GonioError:
    """The exception for a reply of `status` whose body is goniod's error form (or not)."""
    import json

    code, message, parsed = "", f"HTTP {status}", {}
    try:
        parsed = json.loads(body)
        code = parsed["error"]["code"]
        message = parsed["error"]["message"]
    except (ValueError, KeyError, TypeError):
        pass
    kind = {401: Unauthorized, 403: Forbidden, 404: NotFound, 409: Conflict}.get(status)
    if kind is None:
        kind = ServerError if status >= 500 else BadRequest
    return kind(status, code, message, parsed if isinstance(parsed, dict) else {})
