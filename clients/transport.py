"""The one zenoh config builder of seagrip, for the client, the daemon and the tools.

Every session seagrip opens has explicit endpoints and multicast scouting off (nothing is found
or announced on the network by itself). A JSON5 ``config_file`` (TLS, user/password, access
control; see ``deploy/``) is the base; the endpoints, mode, shared memory flag and credentials
given here replace the file's. Imports only the standard library, zenoh and the error tree.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import zenoh

from seagrip.controllers.errors import ConfigError

MODES = ("client", "peer", "router")
ENDPOINT_EXAMPLE = "tcp/127.0.0.1:7447"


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
) -> zenoh.Config:
    """A zenoh config: ``mode`` (client | peer | router), ``listen`` and ``connect`` endpoints
    (one string or several), multicast scouting off, shared memory on or off, and user/password
    authentication if ``user`` or ``password`` is given.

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
    if user is not None or password is not None:
        credentials = {"user": user or "", "password": password or ""}
        settings.append(("transport/auth/usrpwd", "user", json.dumps(credentials)))
    try:
        conf = zenoh.Config.from_file(os.fspath(config_file)) if config_file else zenoh.Config()
    except zenoh.ZError as exc:
        raise ConfigError("config_file", f"{config_file}: {_first_line(exc)}") from None
    for key, field, value in settings:
        try:
            conf.insert_json5(key, value)
        except zenoh.ZError as exc:
            shown = "(credentials)" if field == "user" else value  # never echo a password
            raise ConfigError(field, f"{shown}: {_first_line(exc)}") from None
    return conf


def _first_line(exc: Exception) -> str:
    """zenoh's message without its Rust source location, on one line."""
    text = str(exc).rsplit(" at /", 1)[0]
    return " ".join(line.strip(" |") for line in text.splitlines() if line.strip(" |^-"))


__all__ = ["MODES", "zenoh_config"]
