"""The one exception of the client: a gRPC status with the field path the server names."""

from __future__ import annotations

import re
from typing import Optional

import grpc

# The server's messages start with the field path, e.g. "plant.model.a: must be 6x6" or
# "tracking.reference.waypoints.points[2][0]: must be finite, got NaN".
_FIELD = re.compile(r"^([A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*): (.*)$", re.S)


class LtrMpcError(Exception):
    """A refused or failed call: `code` (a `grpc.StatusCode`), `field` (the field path the message
    starts with, or None), `reason` (the rest of the message) and `message` (all of it)."""

    def __init__(self, code: grpc.StatusCode, message: str):
        self.code = code
        self.message = message
        self.field, self.reason = parse_field(message)
        super().__init__(f"{code.name}: {message}")


def parse_field(message: str) -> "tuple[Optional[str], str]":
    """Split "path.to.field: reason" into (path, reason); (None, message) without a path."""
    m = _FIELD.match(message)
    if m is None:
        return None, message
    return m.group(1), m.group(2)


def from_rpc(e: grpc.RpcError) -> LtrMpcError:
    """The `LtrMpcError` of a failed call."""
    code = e.code() if hasattr(e, "code") else grpc.StatusCode.UNKNOWN
    details = e.details() if hasattr(e, "details") else str(e)
    return LtrMpcError(code or grpc.StatusCode.UNKNOWN, details or "")


def invalid(field: str, reason: str) -> LtrMpcError:
    """An INVALID_ARGUMENT raised on the client side, before any call (same form as the server's)."""
    return LtrMpcError(grpc.StatusCode.INVALID_ARGUMENT, f"{field}: {reason}")
