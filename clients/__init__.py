"""Thin clients of seagripd: wire protocol, Python client API and CLI.

    from seagrip.clients import AsyncGripper, Gripper, NotConnected, RequestRejected, Result

Importing this package pulls in nothing; ``Gripper`` (with zenoh), the typed ``State`` and
``Event`` and the handles are loaded on first use, so ``seagrip.clients.errors`` (imported by every
layer) does not drag zenoh into pure code. The exceptions are the one error tree of seagrip.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from . import errors
from .errors import *  # noqa: F403 (the error tree, listed once in .errors)

if TYPE_CHECKING:  # what a type checker sees of the exports _LAZY loads
    from .aio import AsyncGripper as AsyncGripper
    from .client import Gripper as Gripper
    from .handles import GraspHandle as GraspHandle
    from .handles import PoseHandle as PoseHandle
    from .handles import RequestHandle as RequestHandle
    from .handles import ResetHandle as ResetHandle
    from .handles import Result as Result
    from .messages import Event as Event
    from .messages import State as State

# each export not loaded yet, and the module that defines it
_LAZY: dict[str, str] = {
    "AsyncGripper": ".aio",
    "Event": ".messages",
    "GraspHandle": ".handles",
    "Gripper": ".client",
    "PoseHandle": ".handles",
    "RequestHandle": ".handles",
    "ResetHandle": ".handles",
    "Result": ".handles",
    "State": ".messages",
}

__all__ = [*_LAZY, *errors.__all__]


def __dir__() -> list[str]:
    """The exports too, although the client's are loaded on first use."""
    return sorted({*globals(), *__all__})


def __getattr__(name: str) -> Any:
    """An export not loaded yet, from the module that defines it."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
