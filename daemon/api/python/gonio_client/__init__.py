"""gonio_client: goniod's API from Python (Client), its event stream, and a planned scan as a
Bluesky-style flyer (ScanFlyer). The standard library alone; numpy, where installed, for frames
as arrays."""

from .client import Client, Event, Reply
from .errors import BadRequest, Conflict, Forbidden, GonioError, NotFound, ServerError, Unauthorized, Unreachable
from .flyer import ScanFlyer, Status

__all__ = [
    "Client",
    "Event",
    "Reply",
    "ScanFlyer",
    "Status",
    "GonioError",
    "BadRequest",
    "Unauthorized",
    "Forbidden",
    "NotFound",
    "Conflict",
    "ServerError",
    "Unreachable",
]
