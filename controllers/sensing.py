"""From raw SEA readings to proprioception: joint angles, filtered velocities, joint torques."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .base import Proprioception
from .checks import four
from .errors import ConfigError
from .sea import SeaModel


class ProprioceptionFilter:
    """Turns motor and pulley angles into :class:`Proprioception`, tick by tick.

    Joint velocity is the finite difference of joint angle through a first-order low-pass
    filter with cut-off ``velocity_cutoff_hz`` [Hz].

    The arithmetic runs on plain floats (four values: numpy's per-call overhead would dominate).
    :meth:`update` returns the sample as a :class:`Proprioception` of numpy arrays; a caller that
    computes on floats uses :meth:`update_lists` and :attr:`lists`, and the arrays are built only
    if someone asks for them (:meth:`proprioception`).
    """

    def __init__(self, model: SeaModel, velocity_cutoff_hz: float = 40.0):
        if not (isinstance(velocity_cutoff_hz, int | float) and velocity_cutoff_hz > 0):
            raise ConfigError("velocity_cutoff_hz", f"must be > 0 Hz, got {velocity_cutoff_hz!r}")
        self.model = model
        self.velocity_cutoff_hz = velocity_cutoff_hz
        # joint_per_pulley [rad/rad] and torque_per_deflection [N*m/rad], 4 each
        self._maps = (*model.joint_per_pulley.tolist(), *model.torque_per_deflection.tolist())
        self._alpha_dt: float | None = None  # [s] the tick length of the cached filter gain
        self._alpha = 0.0
        self.lists: tuple[list[float], ...] | None = None
        self._sample: tuple | None = None  # (t, motor, pulley, q, qd, tau) of the last update
        self._proprioception: Proprioception | None = None  # ... as built from it
        self.reset()

    def reset(self) -> None:
        self._last_t: float | None = None
        self._last_q: tuple[float, ...] = ()  # [rad]
        self._qd = (0.0, 0.0, 0.0, 0.0)  # [rad/s]

    def update(
        self, t: float, motor: np.ndarray | Sequence[float], pulley: np.ndarray | Sequence[float]
    ) -> Proprioception:
        """One sample: ``t`` [s] monotonic, ``motor`` and ``pulley`` [rad] (4,).

        Also sets :attr:`lists`: ``(motor, pulley, q, qd, tau)`` of this sample as new lists of
        floats, for callers that go on with plain-float arithmetic (the filter's own state does
        not depend on them: a caller may keep or change them).
        """
        motor, m = four_angles(motor, "motor")
        pulley, p = four_angles(pulley, "pulley")
        self.update_lists(t, motor, pulley, m, p)
        return self.proprioception()

    def update_lists(
        self,
        t: float,
        motor: np.ndarray | tuple[float, ...],
        pulley: np.ndarray | tuple[float, ...],
        m: list[float],
        p: list[float],
    ) -> tuple[list[float], ...]:
        """:meth:`update` for a caller that holds the angles both as float arrays of shape (4,)
        (or tuples of four floats) ``motor``, ``pulley`` and as lists of the same values ``m``,
        ``p`` [rad] (no checks, no conversions): builds no arrays, returns (and sets)
        :attr:`lists` (``m`` and ``p`` become part of it)."""
        # unrolled over the four actuators: a comprehension costs more than its arithmetic here
        m0, m1, m2, m3 = m
        p0, p1, p2, p3 = p
        j0, j1, j2, j3, k0, k1, k2, k3 = self._maps
        q0, q1, q2, q3 = p0 * j0, p1 * j1, p2 * j2, p3 * j3
        t0, t1, t2, t3 = k0 * (m0 - p0), k1 * (m1 - p1), k2 * (m2 - p2), k3 * (m3 - p3)
        last_t = self._last_t
        if last_t is not None and t > last_t:
            dt = t - last_t
            if dt != self._alpha_dt:  # a fixed-rate loop computes the gain once
                self._alpha_dt = dt
                self._alpha = 1.0 - math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * dt)
            a = self._alpha
            v0, v1, v2, v3 = self._qd
            l0, l1, l2, l3 = self._last_q
            self._qd = (  # qd += alpha * (raw - qd), raw the finite difference [rad/s]
                v0 + a * ((q0 - l0) / dt - v0),
                v1 + a * ((q1 - l1) / dt - v1),
                v2 + a * ((q2 - l2) / dt - v2),
                v3 + a * ((q3 - l3) / dt - v3),
            )
        q = self._last_q = (q0, q1, q2, q3)
        self._last_t = t
        self._sample = (t, motor, pulley, q, self._qd, (t0, t1, t2, t3))
        self._proprioception = None
        self.lists = lists = (m, p, [q0, q1, q2, q3], list(self._qd), [t0, t1, t2, t3])
        return lists

    def proprioception(self) -> Proprioception:
        """The last sample as :class:`Proprioception` (built once per sample, then the same
        object). Raises :class:`ConfigError` before the first sample."""
        if self._proprioception is None:
            if self._sample is None:
                raise ConfigError("proprioception", "no sample yet: update() first")
            t, motor, pulley, q, qd, tau = self._sample
            if type(motor) is not np.ndarray:  # a reading's tuples (arrays pass through)
                motor, pulley = np.array(motor), np.array(pulley)
            self._proprioception = Proprioception(
                t, motor, pulley, np.array(q), np.array(qd), np.array(tau)
            )
        return self._proprioception


_FLOAT = np.dtype(float)


def four_angles(values: np.ndarray | Sequence[float], name: str) -> tuple[np.ndarray, list]:
    """``values`` [rad] as a float array of shape (4,) (the same object if it already is one)
    and as a list of floats; raises :class:`ConfigError` naming ``name`` otherwise."""
    if type(values) is not np.ndarray or values.dtype is not _FLOAT or values.shape != (4,):
        values = four(name, values)
    return values, values.tolist()
