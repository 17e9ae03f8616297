"""The errors a client sees: the one error tree of seagrip (:mod:`seagrip.controllers.errors`,
standard library only), re-exported for client code."""

from __future__ import annotations

from seagrip.controllers.errors import (
    ConfigError,
    InvalidPhase,
    NotConnected,
    RequestRejected,
    RequestTimeout,
    SeagripError,
)

__all__ = [
    "ConfigError",
    "InvalidPhase",
    "NotConnected",
    "RequestRejected",
    "RequestTimeout",
    "SeagripError",
]
