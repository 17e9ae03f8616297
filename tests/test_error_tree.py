"""The error tree survives pickling: worker processes and Ray tasks send errors back whole."""

import pickle

import pytest

from seagrip.controllers.errors import (
    BusFault,
    ConfigError,
    DriverConfigError,
    InvalidPhase,
    RequestRejected,
    Unsupported,
)
from seagrip.controllers.registry import ControllerError


@pytest.mark.parametrize(
    "error",
    [
        ConfigError("sweep.locations", "must be a list"),
        DriverConfigError("hardware.port", "no such device"),
        RequestRejected("bad_request", "ratio: must be in (0, 2]", "ratio"),
        InvalidPhase("transition", "idle", ("hold",)),
        Unsupported("this driver cannot reset a scene"),
        BusFault("servo 2: crc mismatch"),
        ControllerError("pd_squeeze", "step returned a non-finite command [nan, 0, 0, 0]"),
    ],
)
def test_an_error_comes_back_from_pickle_with_its_type_message_and_fields(error):
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error)
    for name in ("field", "reason", "code", "message", "phase", "action", "name"):
        assert getattr(back, name, None) == getattr(error, name, None)
