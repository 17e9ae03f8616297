"""The one zenoh config builder of seagrip, for the client, the daemon and the tools.

Every session seagrip opens has explicit endpoints and multicast scouting off (nothing is found
or announced on the network by itself). A JSON5 ``config_file`` (TLS, user/password, access
control; see ``deploy/``) is the base; the endpoints, mode, shared memory flag and credentials
given here replace the file's. Imports only the standard library, zenoh and the error tree.

How a session behaves when the network fails is set here too (:data:`LINK_SETTINGS`, each used
unless the config file sets that key itself):

* ``transport/link/tx/lease`` 3000 ms with 4 keep-alives per lease: a session whose peer (a
  router, the daemon, a client) has sent nothing for 3 s closes that link. The client then sees
  the daemon's liveliness token go (its :meth:`~seagrip.clients.client.Gripper.state` raises
  :class:`NotConnected`), and the daemon frees the queue of a client it cannot reach. zenoh's
  default, 10 s, would keep a dead link up that long.
* ``connect/retry``: a lost connection is retried after 250 ms, then at growing periods up to
  1 s, for as long as the session is open (zenoh's default waits up to 4 s between attempts).
  A client reconnects to its router or daemon by itself, and so does a daemon to its routers.
* ``connect/timeout_ms`` and ``connect/exit_on_failure`` stay zenoh's: a client whose endpoint
  answers nothing when it opens fails at once (``NotConnected``); a peer or router (the daemon)
  starts anyway and keeps connecting in the background.

One more setting is not in the config: zenoh sets ``SO_LINGER`` 10 s on its TCP links, so closing
a link to a peer that became unreachable with bytes still unsent (its lease ran out) blocks the
thread that closes it for up to 10 s, and that is a worker of zenoh's receive runtime (2 threads
by default). With two such peers gone at once, nothing from any other peer (commands, queries) is
processed for 10 s. :func:`use_receive_workers` gives that runtime more threads (through the
``ZENOH_RUNTIME`` environment variable, read when the first session opens); the daemon calls it.
"""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Sequence

import zenoh

from seagrip.controllers.errors import ConfigError

MODES = ("client", "peer", "router")
ENDPOINT_EXAMPLE = "tcp/127.0.0.1:7447"
LEASE_MS = 3000  # [ms] a link silent this long is closed
KEEP_ALIVE = 4  # keep-alive messages per lease
RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
LINK_SETTINGS: tuple[tuple[str, str], ...] = (  # (zenoh key, JSON5 value)
    ("transport/link/tx/lease", json.dumps(LEASE_MS)),
    ("transport/link/tx/keep_alive", json.dumps(KEEP_ALIVE)),
    ("connect/retry", json.dumps(RETRY)),
)
"""The reconnect and lease settings of every session (see the module docstring)."""
RECEIVE_WORKERS = 8  # zenoh RX runtime threads: this many unreachable peers may close at once


def use_receive_workers(workers: int = RECEIVE_WORKERS) -> bool:
    """Ask zenoh for ``workers`` receive-runtime threads (``ZENOH_RUNTIME='(rx: (worker_threads:
    N))'``) unless ``ZENOH_RUNTIME`` is set already; takes effect only if no zenoh session was
    opened in this process yet. Returns whether it set the variable."""
    if "ZENOH_RUNTIME" in os.environ:
        return False
    os.environ["ZENOH_RUNTIME"] = f"(rx: (worker_threads: {int(workers)}))"
    return True


def _endpoints(value: str | Sequence[str], field: str) -> list[str]:
    endpoints = [value] if isinstance(value, str) else list(value)
    for ep in endpoints:
        if not isinstance(ep, str) or "/" not in ep:
            raise ConfigError(
                field, f"{ep!r}: expected <protocol>/<address>, e.g. {ENDPOINT_EXAMPLE}"
            )
    return endpoints


def zenoh_config(
    *,
    mode: str = "client",
    listen: str | Sequence[str] = (),
    connect: str | Sequence[str] = (),
    config_file: str | os.PathLike[str] | None = None,
    shared_memory: bool = False,
    user: str | None = None,
    password: str | None = None,
    open_timeout: float | None = None,
    link_settings: Sequence[tuple[str, str]] = LINK_SETTINGS,
) -> zenoh.Config:
    """A zenoh config: ``mode`` (client | peer | router), ``listen`` and ``connect`` endpoints
    (one string or several), multicast scouting off, shared memory on or off, and user/password
    authentication if ``user`` or ``password`` is given. ``open_timeout`` [s]: the longest wait
    for a peer to complete the session handshake (``transport/unicast/open_timeout``; zenoh's
    default 10 s), so that opening a session to a peer that accepts TCP connections but does not
    answer (a frozen daemon) fails within the caller's own timeout. ``link_settings``: the
    (zenoh key, JSON5 value) pairs used unless the config file sets that key
    (:data:`LINK_SETTINGS`, the daemon adds its own).

    Raises :class:`ConfigError` naming the argument (``mode``, ``listen``, ``connect``,
    ``config_file``, ``user``) when zenoh refuses it.
    """
    if mode not in MODES:
        raise ConfigError("mode", f"{mode!r}; choose one of {', '.join(MODES)}")
    settings: list[tuple[str, str, str]] = [  # (zenoh key, our argument, JSON5 value)
        ("mode", "mode", json.dumps(mode)),
        ("scouting/multicast/enabled", "mode", "false"),
    ]
    for field, value in (("listen", listen), ("connect", connect)):
        endpoints = _endpoints(value, field)
        if endpoints:
            settings.append((f"{field}/endpoints", field, json.dumps(endpoints)))
    settings.append(
        ("transport/shared_memory/enabled", "shared_memory", json.dumps(bool(shared_memory)))
    )
    if open_timeout is not None:
        open_ms = max(1, round(open_timeout * 1e3))
        settings.append(("transport/unicast/open_timeout", "open_timeout", json.dumps(open_ms)))
    if user is not None or password is not None:
        credentials = {"user": user or "", "password": password or ""}
        settings.append(("transport/auth/usrpwd", "user", json.dumps(credentials)))
    try:
        conf = zenoh.Config.from_file(os.fspath(config_file)) if config_file else zenoh.Config()
    except zenoh.ZError as exc:
        raise ConfigError("config_file", f"{config_file}: {first_line(exc)}") from None
    for key, field, value in settings:
        try:
            conf.insert_json5(key, value)
        except zenoh.ZError as exc:
            shown = "(credentials)" if field == "user" else value  # never echo a password
            raise ConfigError(field, f"{shown}: {first_line(exc)}") from None
    defaults = zenoh.Config()
    for key, value in link_settings:
        if conf.get_json(key) == defaults.get_json(key):  # the file does not set it
            conf.insert_json5(key, value)
    return conf


FILE_KEYS = (  # zenoh config keys that name a file zenoh reads when a session opens
    "transport/auth/usrpwd/dictionary_file",
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
)


def check_files(conf: zenoh.Config) -> None:
    """Raise :class:`ConfigError` (``config_file``) naming the key when a file the zenoh config
    names (credentials, TLS keys and certificates: :data:`FILE_KEYS`) is missing or
    unreadable, before zenoh would fail on it with a message carrying its source paths."""
    for key in FILE_KEYS:
        try:
            value = json.loads(conf.get_json(key))
        except (zenoh.ZError, ValueError):
            continue
        if not isinstance(value, str) or not value:
            continue
        if not os.path.isfile(value):
            raise ConfigError("config_file", f"{key}: {value}: no such file")
        if not os.access(value, os.R_OK):
            raise ConfigError("config_file", f"{key}: {value}: not readable by this user")


PROBE_TIMEOUT_S = 0.5  # [s] longest wait for a TCP connection in :func:`reachability`


def reachability(endpoints: Sequence[str], timeout: float = PROBE_TIMEOUT_S) -> str:
    """What a TCP connection to each ``tcp/host:port`` endpoint finds, in words, for the
    message of a peer that did not answer: ``accepts TCP connections`` (a process listens but
    its zenoh does not answer: frozen, overloaded or not zenoh), ``refuses connections`` (nothing
    listens) or why it could not be reached. Other protocols are left out; "" if none is TCP."""
    found = []
    for ep in endpoints:
        proto, _, address = ep.partition("/")
        if proto != "tcp" or ":" not in address:
            continue
        host, _, port = address.rpartition(":")
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
                found.append(f"{ep} accepts TCP connections")
        except ConnectionRefusedError:
            found.append(f"{ep} refuses connections (nothing listens there)")
        except (OSError, ValueError) as exc:
            found.append(f"{ep} is not reachable ({type(exc).__name__}: {exc})")
    return "; ".join(found)


_RUST_LOCATION = re.compile(r"\s+at /\S+?\.rs:\d+\.?")


def first_line(exc: Exception) -> str:
    """zenoh's message without its Rust source locations, on one line."""
    text = _RUST_LOCATION.sub("", str(exc))
    return " ".join(line.strip(" |") for line in text.splitlines() if line.strip(" |^-"))


__all__ = [
    "LINK_SETTINGS",
    "MODES",
    "RECEIVE_WORKERS",
    "check_files",
    "first_line",
    "reachability",
    "use_receive_workers",
    "zenoh_config",
]
