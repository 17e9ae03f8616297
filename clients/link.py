"""The connection of the client to one seagripd: the zenoh session, the daemon's liveliness
token, and the queries (``info``, the commands, the flight recorder, the simulated scene) with
errors that say what happened. :class:`~seagrip.clients.client.Gripper` adds the telemetry and
the requests in progress on top."""

from __future__ import annotations

import math
import threading
import time
import weakref
from collections.abc import Sequence
from typing import Any

import zenoh

from . import protocol
from .errors import ConfigError, NotConnected, RequestRejected, RequestTimeout, SeagripError
from .protocol import Code, F, Key
from .transport import reachability, zenoh_config

__all__ = ["GripperLink", "client_config", "find_grippers"]

ZENOH_TIMEOUT = "Timeout"  # the payload of the error reply zenoh gives a query that timed out

_left_open: weakref.WeakSet[GripperLink] = weakref.WeakSet()


def _close_left_open() -> None:
    """Close the links a program left open as it ends: zenoh delivers to Python callbacks on a
    thread that is not a daemon thread, so one open session would keep the interpreter from
    exiting."""
    for link in list(_left_open):
        link.close()


# threading's own exit hooks run before it joins the non-daemon threads (atexit's run after)
threading._register_atexit(_close_left_open)


def client_config(
    connect: str | Sequence[str] = protocol.DEFAULT_ENDPOINT,
    *,
    config_file: str | None = None,
    user: str | None = None,
    password: str | None = None,
    shared_memory: bool = False,
    open_timeout: float | None = None,
) -> zenoh.Config:
    """zenoh client config: explicit endpoints, no multicast scouting, optional credentials,
    opening gives up after ``open_timeout`` [s] (:func:`seagrip.clients.transport.zenoh_config`
    in client mode)."""
    return zenoh_config(
        mode="client",
        connect=connect,
        config_file=config_file,
        shared_memory=shared_memory,
        user=user,
        password=password,
        open_timeout=open_timeout,
    )


def find_grippers(session: zenoh.Session, timeout: float = 1.0) -> list[str]:
    """Ids of the grippers whose liveliness token ``seagrip/<id>/alive`` the session sees."""
    ids = set()
    for reply in session.liveliness().get(f"seagrip/*/{Key.ALIVE}", timeout=timeout):
        if reply.ok is not None:
            parts = str(reply.ok.key_expr).split("/")
            if len(parts) == 3:
                ids.add(parts[1])
    return sorted(ids)


def _describe(endpoints: Sequence[str]) -> str:
    return ", ".join(endpoints) if endpoints else "the endpoints of the zenoh config"


class GripperLink:
    """The session to one seagripd (keys ``seagrip/<id>/...``) and its queries; see
    :class:`~seagrip.clients.client.Gripper` for the arguments. Subclasses declare their own
    subscriptions in :meth:`_declare` and hear of the daemon going away in :meth:`_daemon_gone`.
    """

    def __init__(
        self,
        id: str = protocol.DEFAULT_ID,  # noqa: A002 - the gripper id is called id on the wire
        connect: str | Sequence[str] = protocol.DEFAULT_ENDPOINT,
        *,
        timeout: float = 2.0,
        config: zenoh.Config | None = None,
        user: str | None = None,
        password: str | None = None,
        config_file: str | None = None,
    ):
        if not protocol.valid_id(id):
            raise ConfigError("id", f"invalid gripper id {id!r} (letters, digits, - and _)")
        self.id = id
        self.timeout = timeout
        self.endpoints: list[str] = []  # for messages; unknown with a ready config
        if config is None:
            self.endpoints = [connect] if isinstance(connect, str) else list(connect)
        self._config = config or client_config(
            connect, config_file=config_file, user=user, password=password, open_timeout=timeout
        )
        self._credentials = user is not None or password is not None
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._state_cond = threading.Condition(self._lock)  # notified on state and presence
        self._present: bool | None = None  # the daemon's liveliness token (None: not seen)
        self._gone_at = -math.inf  # [s] monotonic: states received before this are void
        self._id_checked = False  # liveliness showed this id once (see _check_id)

    def _declare(self, session: zenoh.Session) -> list:
        """The subscriptions of a subclass, declared by :meth:`open` (none here)."""
        return []

    def _daemon_gone(self, error: NotConnected) -> None:
        """The daemon's liveliness token went away (called on a zenoh thread)."""

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> GripperLink:
        """Open the zenoh session and subscribe; :class:`NotConnected` names the endpoint when
        nothing listens there."""
        if self._session is not None:
            return self
        try:
            self._session = zenoh.open(self._config)
        except zenoh.ZError:
            refused = " (or it refused these credentials)" if self._credentials else ""
            found = reachability(self.endpoints)
            if "accepts TCP" in found:  # something listens, its zenoh did not answer in time
                raise NotConnected(
                    f"no zenoh session within {self.timeout:g} s: {found}, but nothing answered "
                    f"there{refused} (a frozen or overloaded seagripd, or not zenoh)"
                ) from None
            raise NotConnected(
                f"no seagripd answers at {_describe(self.endpoints)}{refused}: start seagripd "
                "there, or connect to the endpoint it listens on"
            ) from None
        s = self._session
        self._subs = [
            s.liveliness().declare_subscriber(
                protocol.key(self.id, Key.ALIVE), self._on_alive, history=True
            ),
            *self._declare(s),
        ]
        _left_open.add(self)
        return self

    def close(self) -> None:
        """Close the session (a program that ends with it open has it closed on the way out)."""
        _left_open.discard(self)
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> GripperLink:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._session is not None

    @property
    def daemon_present(self) -> bool | None:
        """Whether the daemon's liveliness token is there: True, False once it went away (the
        daemon stopped or the link to it is down), None before this session saw it at all."""
        return self._present

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise NotConnected(
                f"Gripper {self.id!r} is not open: use `with Gripper(...) as g:` or call open()"
            )
        return self._session

    # --- the daemon's liveliness token ---------------------------------------------------------
    def _on_alive(self, sample: zenoh.Sample) -> None:
        if str(sample.key_expr) != protocol.key(self.id, Key.ALIVE):
            return
        present = sample.kind == zenoh.SampleKind.PUT
        with self._state_cond:
            self._present = present
            if not present:
                self._gone_at = time.monotonic()
            self._state_cond.notify_all()
        if not present:
            self._daemon_gone(NotConnected(self._gone_message("while the request was in progress")))

    def _gone_message(self, what: str) -> str:
        return (
            f"seagrip/{self.id}: the daemon's liveliness token went away {what} (seagripd "
            "stopped, or the network to it has been down for longer than the zenoh lease)"
        )

    def _check_id(self) -> None:
        """Before the first wait: when this gripper's liveliness token has not been seen and
        other grippers are there, :class:`NotConnected` at once, naming them (not after the
        whole timeout)."""
        if self._present is not None or self._id_checked:
            return
        try:
            ids = self.grippers(timeout=min(self.timeout, 1.0))
        except zenoh.ZError:
            return
        self._id_checked = True
        if ids and self.id not in ids:
            self._id_checked = False  # it may come up later: ask again next time
            raise NotConnected(
                f"no gripper {self.id!r} at {_describe(self.endpoints)}; grippers there: "
                f"{', '.join(ids)}"
            )

    # --- queries ------------------------------------------------------------------------------
    def grippers(self, timeout: float = 1.0) -> list[str]:
        """Ids of the grippers seen through liveliness (``seagrip/*/alive``)."""
        return find_grippers(self.session, timeout)

    def _silence(self, message: str, at_once: bool = False) -> SeagripError:
        """The error for "nothing came": :class:`NotConnected` (with the ids that are there) when
        this gripper's liveliness token is absent, else :class:`RequestTimeout`.

        at_once: the query ended without a reply before its timeout."""
        denied = (
            " although its liveliness token is there: access control may deny this user that key"
            if at_once
            else ""
        )
        if self._present:  # the token is there: no need to ask the network again
            return RequestTimeout(message + denied)
        if self._present is False:
            ago = f"{time.monotonic() - self._gone_at:.2f} s ago"
            return NotConnected(f"{message}: {self._gone_message(ago)}")
        try:
            ids = self.grippers(timeout=min(self.timeout, 1.0))
        except zenoh.ZError:
            ids = []
        if self.id in ids:
            return RequestTimeout(message + denied)
        where = _describe(self.endpoints)
        if ids:
            return NotConnected(
                f"no gripper {self.id!r} at {where}; grippers there: {', '.join(ids)}"
            )
        found = reachability(self.endpoints)
        if "accepts TCP" in found:
            return NotConnected(f"{message}: {found}, but no seagripd answers there")
        return NotConnected(
            f"no seagripd answers at {where}: start seagripd there, or connect to the endpoint "
            "it listens on"
        )

    def _query(self, key: str, payload: bytes | None, timeout: float | None) -> dict[str, Any]:
        """The decoded first reply to ``get(key, payload)``. Errors say which of three things
        happened: no reply within ``timeout`` (zenoh ends the query with its timeout error), a
        query that ended at once without any reply (nothing answers that key: no daemon, or
        access control denies it), or an error reply from zenoh (``transport``)."""
        self.session  # noqa: B018 - NotConnected at once when not open
        self._check_id()
        timeout = self.timeout if timeout is None else timeout
        start = time.monotonic()
        try:
            for reply in self.session.get(key, payload=payload, timeout=timeout):
                if reply.ok is not None:  # the first reply (only the daemon may answer)
                    return protocol.decode(reply.ok.payload.to_bytes())
                text = reply.err.payload.to_bytes().decode("utf-8", "replace")  # any bytes
                if text == ZENOH_TIMEOUT or time.monotonic() - start >= timeout:
                    raise self._silence(f"no reply from {key} within {timeout:g} s")
                raise RequestRejected(
                    Code.TRANSPORT, f"{key}: zenoh answered an error: {text[:200]}"
                )
        except zenoh.ZError as exc:
            raise NotConnected(f"{key}: the query failed: {exc}") from None
        took = time.monotonic() - start
        if took >= timeout:
            raise self._silence(f"no reply from {key} within {timeout:g} s")
        raise self._silence(
            f"no reply from {key}: the query ended after {took * 1e3:.0f} ms without one",
            at_once=True,
        )

    def request(
        self, verb: str, fields: dict[str, Any] | None = None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Send ``verb`` with ``fields``; return the ok reply or raise :class:`RequestRejected`.
        The request carries ``expires`` (now plus the timeout): a daemon that could only apply
        it after this client stopped waiting refuses it (``expired``) instead."""
        timeout = self.timeout if timeout is None else timeout
        fields = {**(fields or {}), F.EXPIRES.value: protocol.expires_after(timeout)}
        reply = self._query(protocol.cmd_key(self.id, verb), protocol.encode(fields), timeout)
        if not reply.get(F.OK):
            error = reply.get(F.ERROR) or {}
            raise RequestRejected(
                error.get(F.CODE, Code.MALFORMED), error.get(F.MESSAGE, "reply without an error")
            )
        return reply

    def request_raw(
        self, verb: str, payload: bytes | None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Send raw bytes to ``cmd/<verb>`` and return the decoded reply map, ok or not."""
        return self._query(protocol.cmd_key(self.id, verb), payload, timeout)

    def info(self, timeout: float | None = None) -> dict[str, Any]:
        """Version, driver, rate, joint names, limits, gains, calibration summary."""
        return self._query(protocol.key(self.id, Key.INFO), None, timeout)

    def recorder(self, last_s: float | None = None, timeout: float | None = None) -> dict[str, Any]:
        """The daemon's flight recorder: the reply of ``seagrip/<id>/recorder``, whose ``data``
        is an MCAP recording of every state and event of the last ``last_s`` [s] (None: all it
        keeps). Raises :class:`RequestRejected` when the daemon refuses (recorder off)."""
        fields = {} if last_s is None else {"last_s": last_s}
        reply = self._query(protocol.key(self.id, Key.RECORDER), protocol.encode(fields), timeout)
        if not reply.get(F.OK):
            error = reply.get(F.ERROR) or {}
            raise RequestRejected(
                error.get(F.CODE, Code.MALFORMED), error.get(F.MESSAGE, "reply without an error")
            )
        return reply

    def scene(self, timeout: float | None = None) -> dict[str, Any] | None:
        """The simulated scene (sim driver only): ``{"mjcf", "qpos", "time"}``, the MuJoCo
        model's XML, every joint position and the simulated time [s]; None from another driver.
        The simulator's ground truth, which the gripper does not sense."""
        reply = self._query(protocol.key(self.id, Key.SCENE), None, timeout)
        if not reply.get(F.OK):
            error = reply.get(F.ERROR) or {}
            if error.get(F.CODE) == Code.UNSUPPORTED:
                return None
            raise RequestRejected(
                error.get(F.CODE, Code.MALFORMED), error.get(F.MESSAGE, "reply without an error")
            )
        return reply.get("scene")

    def alive(self, timeout: float = 1.0) -> bool:
        """Whether the daemon's liveliness token is present."""
        replies = self.session.liveliness().get(protocol.key(self.id, Key.ALIVE), timeout=timeout)
        return any(reply.ok is not None for reply in replies)
