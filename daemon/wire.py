"""The supervisor's outputs as wire maps (``seagrip/<id>/state``, ``event`` and replies)."""

from __future__ import annotations

from enum import Enum
from typing import Any

import numpy as np

from seagrip.clients import protocol
from seagrip.clients.protocol import F
from seagrip.controllers.outputs import GripperState, Reply, SupervisorEvent, gripper_fields
from seagrip.controllers.params import GripperParams


def state_message(state: GripperState) -> dict[str, Any]:
    """The state map (without ``v``), still without the gripper-level fields that
    :class:`GripperFields` adds where it is published."""
    return state._asdict()


class GripperFields:
    """Adds ``aperture``, ``fingertips`` and ``grip_force`` to a state map, on the thread that
    publishes it (they follow from ``q`` and ``tau``: the tick need not compute them)."""

    def __init__(self, params: GripperParams):
        self.params = params

    def __call__(self, message: dict[str, Any]) -> None:
        message.update(gripper_fields(self.params, message["q"], message["tau"]))


def event_message(event: SupervisorEvent) -> dict[str, Any]:
    """The event map (without ``v``): ``t``, ``seq``, ``kind``, ``request`` and the details
    (a detail that would shadow one of those is renamed ``detail_<name>``)."""
    out: dict[str, Any] = {
        F.T.value: event.t,
        F.SEQ.value: event.seq,
        F.KIND.value: event.kind,
        F.REQUEST.value: event.request,
    }
    for k, v in event.details.items():
        out[k if k not in out and k != F.V else f"detail_{k}"] = plain(v)
    return out


def reply_message(reply: Reply) -> dict[str, Any]:
    if reply.ok:
        return protocol.ok_reply(**{k: plain(v) for k, v in reply.fields.items()})
    return protocol.error_reply(reply.code, reply.message)


def plain(value: Any) -> Any:
    """A msgpack-friendly copy: enums to their values, numpy numbers and arrays to Python's."""
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    return value
