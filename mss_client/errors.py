"""Exceptions of the client library.

    MSSError
    ├── InvalidArgument         a mistake caught before anything is sent (``field``, ``details``);
    │   │                       also a ValueError
    │   └── InvalidEndpoint     an endpoint ZeroMQ cannot connect to (no ``tcp://``, no port)
    ├── TransportError          no answer: the server is down, unreachable or too slow
    │   └── ConnectionFailed    no server answered the first request (hello): names the endpoint
    └── ServerError             the server answered with an error reply (``code``, ``details``)
        ├── BadRequest          bad_request, unsupported_version
        ├── NotFound            not_found
        ├── NameTaken           name_taken
        ├── NotPermitted        not_permitted
        │   └── NotOwner        not_owner
        ├── QuotaExceeded       quota_exceeded
        ├── WrongMode           wrong_mode, no_streaming_camera
        ├── ShuttingDown        shutting_down
        └── InternalServerError internal
"""

from __future__ import annotations


class MSSError(Exception):
    pass


class InvalidArgument(MSSError, ValueError):
    """A request this client would not send: a field out of range, an unknown camera type or
    pass, a misspelt field. ``field`` names the first offending field (dotted), ``details``
    lists every problem as pydantic reports it."""

    def __init__(self, message: str, field: str | None = None, details: list | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.details = details or []


class InvalidEndpoint(InvalidArgument):
    """An endpoint ZeroMQ cannot connect to."""


class TransportError(MSSError):
    pass


class ConnectionFailed(TransportError):
    """Nothing answered at the endpoint: no server there, a wrong host or port, or a firewall."""


class ServerError(MSSError):
    def __init__(self, code: str, message: str, details: list | None = None) -> None:
        super().__init__(f"[{code}] {message}")
        self.code = code
        self.message = message
        self.details = details or []


class BadRequest(ServerError):
    pass


class NotFound(ServerError):
    pass


class NameTaken(ServerError):
    pass


class NotPermitted(ServerError):
    pass


class NotOwner(NotPermitted):
    """The camera belongs to another client."""


class QuotaExceeded(ServerError):
    """The request would take this client over one of the server's per-client limits."""


class WrongMode(ServerError):
    pass


class ShuttingDown(ServerError):
    pass


class InternalServerError(ServerError):
    pass


_BY_CODE = {
    "bad_request": BadRequest,
    "unsupported_version": BadRequest,
    "not_found": NotFound,
    "name_taken": NameTaken,
    "not_permitted": NotPermitted,
    "not_owner": NotOwner,
    "quota_exceeded": QuotaExceeded,
    "wrong_mode": WrongMode,
    "no_streaming_camera": WrongMode,
    "shutting_down": ShuttingDown,
    "internal": InternalServerError,
}


def error_for(code: str, message: str, details: list | None = None) -> ServerError:
    return _BY_CODE.get(code, ServerError)(code, message, details)
