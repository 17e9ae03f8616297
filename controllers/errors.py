"""The one error tree of seagrip (standard library only).

Every error raised by seagrip code derives from :class:`SeagripError`. Leaves that have a matching
built-in also inherit it (as python-can's ``CanTimeoutError(CanError, TimeoutError)`` does), so
``except TimeoutError`` or ``except ValueError`` work as well. The tree lives in the domain layer so
that every layer, the thin client included, shares it without importing anything else.

::

    SeagripError
    +-- ConfigError (ValueError)          a config, scenario, calibration file or argument
    +-- RequestRejected                   a request refused, with a wire ``code``
    |   +-- InvalidPhase                  ... because of the current phase (``wrong_phase``)
    |   +-- Unsupported                   ... because the driver cannot do it (``unsupported``)
    +-- RequestTimeout (TimeoutError)     no reply or outcome in time (client)
    +-- NotConnected (ConnectionError)    no daemon answers, or a driver/device is not open
    +-- ControllerError                   a plugin controller failed to load, build or tick
    |                                     (registry.py: it names the plugin; controller_error)
    +-- DriverError                       talking to the actuators went wrong
        +-- DriverTimeout (TimeoutError)
        +-- BusFault (OSError)            corrupt or short bytes, a device hardware error
        +-- DeviceNotConnected            a driver that is not open, a device that went away
        +-- DriverConfigError             (also a ConfigError)
"""

from __future__ import annotations


class SeagripError(Exception):
    """Root of every error raised by seagrip."""


class ConfigError(SeagripError, ValueError):
    """A configuration, scenario or calibration file (or argument) is invalid.

    The message names the offending field.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.reason = message
        super().__init__(f"{field}: {message}")

    def __reduce__(self):  # picklable across worker processes and Ray tasks
        return (type(self), (self.field, self.reason))

    def renamed(self, field: str) -> ConfigError:
        """The same error under another field name (``ratio`` -> ``sim.ratio``)."""
        return ConfigError(field, self.reason)


class RequestRejected(SeagripError):
    """A request was refused (on the wire: ``{"ok": false, "error": {"code", "message"}}``).

    code: a :class:`~seagrip.controllers.vocabulary.Code` value; message: names the field;
    field: the request field at fault, if one is.
    """

    def __init__(self, code: str, message: str, field: str | None = None):
        self.code = str(code)
        self.message = message
        self.field = field
        super().__init__(f"{self.code}: {message}")

    def __reduce__(self):  # picklable across worker processes and Ray tasks
        return (RequestRejected, (self.code, self.message, self.field))


class InvalidPhase(RequestRejected):  # noqa: N818 (the name says what is wrong)
    """The request is not allowed in the current phase (code ``wrong_phase``)."""

    def __init__(self, action: str, phase: str, allowed: tuple[str, ...] = ()):
        self.action = action
        self.phase = str(phase)
        names = ", ".join(str(p) for p in allowed) or "none"
        self.allowed = tuple(str(p) for p in allowed)
        super().__init__(
            "wrong_phase", f"{action} is not allowed in phase {self.phase!r} (only in: {names})"
        )

    def __reduce__(self):
        return (InvalidPhase, (self.action, self.phase, self.allowed))


class Unsupported(RequestRejected):  # noqa: N818 (the name says what is wrong)
    """The driver cannot do what the request asks (code ``unsupported``)."""

    def __init__(self, message: str):
        super().__init__("unsupported", message)

    def __reduce__(self):
        return (Unsupported, (self.message,))


class RequestTimeout(SeagripError, TimeoutError):
    """No reply (or no outcome) arrived in time."""


class NotConnected(SeagripError, ConnectionError):
    """No daemon answers on the configured id and endpoints, or a device is not connected."""


class DriverError(SeagripError):
    """Anything that went wrong talking to the actuators."""


class DriverTimeout(DriverError, TimeoutError):
    """A device did not answer within the allowed time."""


class BusFault(DriverError, OSError):
    """Corrupt, short or unexpected bytes on a bus, or a device reporting a hardware error."""


class DeviceNotConnected(DriverError, NotConnected):
    """The driver is not open, or its device went away."""


class DriverConfigError(DriverError, ConfigError):
    """The driver's configuration is invalid; the message names the field."""

    def __init__(self, field: str, message: str):
        ConfigError.__init__(self, field, message)
