"""ROS 2 types of ``seagripd --ros2``: CDR encoding and RIHS01 type hashes from rosbags.

rosbags' Jazzy type store carries the core messages (``sensor_msgs/msg/JointState``,
``action_msgs/msg/*``, ``unique_identifier_msgs/msg/UUID``, ``service_msgs/msg/ServiceEventInfo``);
``control_msgs/action/GripperCommand`` and ``action_msgs/srv/CancelGoal`` are parsed from their
upstream definitions shipped in ``daemon/interfaces/``. Services and actions are expanded the way
``rosidl`` expands them:

* a service ``S`` gives ``S_Request``, ``S_Response``, ``S_Event`` (``info``, ``request[<=1]``,
  ``response[<=1]``) and the service type ``S`` (``request_message``, ``response_message``,
  ``event_message``), whose hash is the service's type hash;
* an action ``A`` gives ``A_Goal``, ``A_Result``, ``A_Feedback``, the services ``A_SendGoal``
  (``goal_id``, ``goal`` -> ``accepted``, ``stamp``) and ``A_GetResult`` (``goal_id`` ->
  ``status``, ``result``), and the message ``A_FeedbackMessage`` (``goal_id``, ``feedback``).

One correction to the store: rosidl describes a ``.msg`` ``char`` as ``uint8`` (type id 3), rosbags
as ``char`` (13), which changes the hash of every type that reaches one
(``service_msgs/msg/ServiceEventInfo``, hence every service). The store used here describes
``char`` as ``uint8``; the CDR encoding of the two is the same byte.
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import Nodetype
from rosbags.typesys.store import Typestore

JOINT_STATE = "sensor_msgs/msg/JointState"
GRIPPER_COMMAND = "control_msgs/action/GripperCommand"
CANCEL_GOAL = "action_msgs/srv/CancelGoal"
GOAL_STATUS_ARRAY = "action_msgs/msg/GoalStatusArray"

_INTERFACES = "interfaces"  # package data of seagrip.daemon


def dds_type_name(name: str) -> str:
    """The DDS type name rmw implementations use: ``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``."""
    pkg, kind, base = name.split("/")
    return f"{pkg}::{kind}::dds_::{base}_"


def _interface_text(relative: str) -> str:
    return resources.files("seagrip.daemon").joinpath(_INTERFACES, relative).read_text()


def _rename_desc(desc: Any, names: dict[str, str]) -> Any:
    kind, rest = desc
    if kind == Nodetype.NAME:
        return (kind, names.get(rest, rest))
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return (kind, (_rename_desc(rest[0], names), rest[1]))
    return desc


def _char_as_uint8(desc: Any) -> Any:
    kind, rest = desc
    if kind == Nodetype.BASE and rest[0] == "char":
        return (kind, ("uint8", rest[1]))
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return (kind, (_char_as_uint8(rest[0]), rest[1]))
    return desc


def _parse(definitions: dict[str, str]) -> dict[str, Any]:
    """Parse ``{full name: .msg text}`` (names like ``pkg/action/Name``): each text is parsed as
    ``pkg/msg/Name`` (so relative references resolve inside the package, as rosidl resolves
    them), then the defined types get their own ``srv``/``action`` names back."""
    names: dict[str, str] = {}
    types: dict[str, Any] = {}
    for full, text in definitions.items():
        pkg, _, base = full.split("/")
        names[f"{pkg}/msg/{base}"] = full
        types.update(get_types_from_msg(text, f"{pkg}/msg/{base}"))
    return {
        names.get(k, k): (consts, [(n, _rename_desc(d, names)) for n, d in fields])
        for k, (consts, fields) in types.items()
    }


def _split(text: str, parts: int) -> list[str]:
    sections = [s.strip("\n") for s in text.split("\n---")]
    if len(sections) != parts:
        raise ValueError(f"expected {parts} sections separated by ---, got {len(sections)}")
    return sections


def service_definitions(name: str, request: str, response: str) -> dict[str, str]:
    """The four types rosidl generates for a service ``name`` (``pkg/srv/S`` or an action's
    ``pkg/action/A_SendGoal``), as ``.msg`` texts."""
    base = name.rsplit("/", 1)[1]
    return {
        f"{name}_Request": request,
        f"{name}_Response": response,
        f"{name}_Event": (
            f"service_msgs/ServiceEventInfo info\n{base}_Request[<=1] request\n"
            f"{base}_Response[<=1] response"
        ),
        name: (
            f"{base}_Request request_message\n{base}_Response response_message\n"
            f"{base}_Event event_message"
        ),
    }


def action_definitions(name: str, text: str) -> dict[str, str]:
    """The types rosidl generates for an action ``pkg/action/A`` from its ``.action`` text."""
    goal, result, feedback = _split(text, 3)
    base = name.rsplit("/", 1)[1]
    out = {f"{name}_Goal": goal, f"{name}_Result": result, f"{name}_Feedback": feedback}
    out.update(
        service_definitions(
            f"{name}_SendGoal",
            f"unique_identifier_msgs/UUID goal_id\n{base}_Goal goal",
            "bool accepted\nbuiltin_interfaces/Time stamp",
        )
    )
    out.update(
        service_definitions(
            f"{name}_GetResult",
            "unique_identifier_msgs/UUID goal_id",
            f"int8 status\n{base}_Result result",
        )
    )
    out[f"{name}_FeedbackMessage"] = (
        f"unique_identifier_msgs/UUID goal_id\n{base}_Feedback feedback"
    )
    return out


def new_typestore() -> Typestore:
    """A Jazzy type store with ``char`` described as ``uint8`` (see the module docstring)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.fielddefs = {
        k: (consts, [(n, _char_as_uint8(d)) for n, d in fields])
        for k, (consts, fields) in store.fielddefs.items()
    }
    return store


@functools.cache
def typestore() -> Typestore:
    """The type store of ``seagripd --ros2``: Jazzy, plus GripperCommand and CancelGoal."""
    store = new_typestore()
    store.register(_parse({"control_msgs/msg/GripperCommand": _interface_text(
        "control_msgs/msg/GripperCommand.msg")}))  # fmt: skip
    definitions = action_definitions(
        GRIPPER_COMMAND, _interface_text("control_msgs/action/GripperCommand.action")
    )
    request, response = _split(_interface_text("action_msgs/srv/CancelGoal.srv"), 2)
    definitions.update(service_definitions(CANCEL_GOAL, request, response))
    store.register(_parse(definitions))
    return store


def type_hash(name: str) -> str:
    """The RIHS01 type hash of ``name`` (a message, or a service for its service hash)."""
    return typestore().hash_rihs01(name)


def serialize(message: object, name: str) -> bytes:
    """CDR (little endian, with the 4-byte encapsulation header) of ``message``."""
    return bytes(typestore().serialize_cdr(message, name))


def deserialize(data: bytes | memoryview, name: str) -> Any:
    return typestore().deserialize_cdr(data, name)


def message_class(name: str) -> type:
    return typestore().types[name]


__all__ = [
    "CANCEL_GOAL",
    "GOAL_STATUS_ARRAY",
    "GRIPPER_COMMAND",
    "JOINT_STATE",
    "action_definitions",
    "dds_type_name",
    "deserialize",
    "message_class",
    "new_typestore",
    "serialize",
    "service_definitions",
    "type_hash",
    "typestore",
]
