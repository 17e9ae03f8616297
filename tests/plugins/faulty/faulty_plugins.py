"""Squeeze controllers that hold the touch command for ``after`` ticks, then fail."""

from __future__ import annotations

import numpy as np

from seagrip.controllers.base import HandController


class _Faulty(HandController):
    def __init__(self, config):
        self.after = int(config.get("after", 5))  # ticks of good commands first
        self.ticks = 0
        self.cmd = np.zeros(4)

    def reset(self, sense, motor_cmd):
        self.cmd = np.array(motor_cmd, dtype=float)

    def step(self, sense, dt):
        self.ticks += 1
        if self.ticks <= self.after:
            return self.cmd
        return self.fail()


class _Raise(_Faulty):
    def fail(self):
        raise RuntimeError(f"deliberate failure after {self.after} ticks")


class _Nan(_Faulty):
    def fail(self):
        return np.array([np.nan, 0.0, 0.0, 0.0])


class _Shape(_Faulty):
    def fail(self):
        return self.cmd[:3]


def raise_in_step(params, config):
    return _Raise(config)


def nan_command(params, config):
    return _Nan(config)


def wrong_shape(params, config):
    return _Shape(config)
