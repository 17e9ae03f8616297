"""Thin clients of seagripd: wire protocol, Python client API and CLI.

    from seagrip.clients import AsyncGripper, Gripper, NotConnected, RequestRejected, Result

Importing this package pulls in nothing; ``Gripper`` and the typed ``State`` and ``Event`` are
loaded (with zenoh and msgpack) on first use, so ``seagrip.clients.errors`` (imported by every
layer) does not drag zenoh into pure code. The exceptions are the one error tree of seagrip.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import errors
from .errors import *  # noqa: F403 (the error tree, listed once in .errors)

if TYPE_CHECKING:
    from .aio import AsyncGripper
    from .client import (
        Event,
        GraspHandle,
        Gripper,
        PoseHandle,
        RequestHandle,
        ResetHandle,
        Result,
        State,
    )

__all__ = [
    "AsyncGripper",
    "Event",
    "GraspHandle",
    "Gripper",
    "PoseHandle",
    "RequestHandle",
    "ResetHandle",
    "Result",
    "State",
]
__all__ += errors.__all__


def __dir__() -> list[str]:
    """The exports too, although the client's are loaded on first use."""
    return sorted({*globals(), *__all__})


def __getattr__(name: str) -> Any:
    """An export not loaded yet: ``AsyncGripper`` from :mod:`.aio`, the rest from :mod:`.client`."""
    if name == "AsyncGripper":
        from . import aio

        return aio.AsyncGripper
    if name in __all__:
        from . import client

        return getattr(client, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
