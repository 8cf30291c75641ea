"""The error codes of the wire protocol (docs/PROTOCOL.md "Error codes"): one enum for the
server, the client and the command line.

The service sends its codes as `{"error": code, "message": ..., "field": ...}`; the client
raises `RemoteError` with one of them, or with one of its own when no reply could be had at
all. `ErrorCode` is a `StrEnum`: a member is equal to its string and is written as it in JSON.
"""

from __future__ import annotations

from enum import StrEnum


class ErrorCode(StrEnum):
    # sent by the service (docs/PROTOCOL.md)
    BAD_REQUEST = "bad_request"  # the message and `field` name what is wrong
    UNKNOWN_CELL = "unknown_cell"  # no such cell here, and the request sent none
    CELL_MISMATCH = "cell_mismatch"  # the request's cell_digest is not this cell's
    TOO_LARGE = "too_large"  # a payload beyond 4 MiB
    TIMEOUT = "timeout"  # a plan not complete by its time limit + its grace: stopped
    BUSY = "busy"  # at capacity: retry (a plan's reply carries retry_after_s)
    UNAVAILABLE = "unavailable"  # shutting down
    INTERNAL = "internal"  # a bug: report it
    # raised by the client when no service reply could be had (docs/DEPLOY.md)
    BAD_CONFIG = "bad_config"  # the zenoh configuration or endpoint cannot be used
    UNREACHABLE = "unreachable"  # nothing accepts connections there
    NO_REPLY = "no_reply"  # no instance answered (none serves the cell, or access was denied)
    CONFLICTING_REPLIES = "conflicting_replies"  # several instances answered and disagree
    TRANSPORT = "transport"  # zenoh failed otherwise


SERVICE_CODES = frozenset(list(ErrorCode)[: list(ErrorCode).index(ErrorCode.INTERNAL) + 1])


def error_code(text: str) -> ErrorCode | str:
    """The member for a code a reply carried, or the text itself (a newer service's code)."""
    try:
        return ErrorCode(text)
    except ValueError:
        return text


__all__ = ["SERVICE_CODES", "ErrorCode", "error_code"]
