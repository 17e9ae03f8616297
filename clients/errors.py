"""The errors a client sees: the one error tree of seagrip (:mod:`seagrip.controllers.errors`,
standard library only), re-exported for client code (and from :mod:`seagrip.clients`).

``SeagripError`` is the root; ``RequestRejected`` (``.code``, ``.message``, ``.field``) a refused
request, ``InvalidPhase`` one refused in this phase; ``RequestTimeout`` no reply or outcome in
time; ``NotConnected`` no daemon, a wrong id (the message lists the ids there) or a Gripper that
is not open; ``ConfigError`` a bad argument (``.field`` names it).
"""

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
