"""From raw SEA readings to proprioception: joint angles, filtered velocities, joint torques."""

from __future__ import annotations

import math
from collections.abc import Sequence

from .base import Proprioception
from .errors import ConfigError
from .sea import SeaModel


class ProprioceptionFilter:
    """Turns motor and pulley angles into :class:`Proprioception`, tick by tick.

    Joint velocity is the finite difference of joint angle through a first-order low-pass
    filter with cut-off ``velocity_cutoff_hz`` [Hz].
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
        self.last: Proprioception | None = None  # the last sample
        self.reset()

    def reset(self) -> None:
        """Forget the velocity history (a gap in the sensing: no velocity across it)."""
        self._last_t: float | None = None
        self._last_q: tuple[float, ...] = ()  # [rad]
        self._qd = (0.0, 0.0, 0.0, 0.0)  # [rad/s]

    def update(self, t: float, motor: Sequence[float], pulley: Sequence[float]) -> Proprioception:
        """One sample: ``t`` [s] monotonic, ``motor`` and ``pulley`` [rad], four floats each
        (not checked: :func:`four_angles` checks a reading). Returns (and keeps as
        :attr:`last`) the sample's :class:`Proprioception`."""
        # unrolled over the four actuators: a comprehension costs more than its arithmetic here
        m0, m1, m2, m3 = motor
        p0, p1, p2, p3 = pulley
        j0, j1, j2, j3, k0, k1, k2, k3 = self._maps
        q0, q1, q2, q3 = p0 * j0, p1 * j1, p2 * j2, p3 * j3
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
        self._last_q = (q0, q1, q2, q3)
        self._last_t = t
        self.last = sense = _new_tuple(
            Proprioception,
            (
                t,
                [m0, m1, m2, m3],
                [p0, p1, p2, p3],
                [q0, q1, q2, q3],
                list(self._qd),
                [k0 * (m0 - p0), k1 * (m1 - p1), k2 * (m2 - p2), k3 * (m3 - p3)],
            ),
        )
        return sense


_new_tuple = tuple.__new__  # Proprioception._make without its Python-level call (every tick)


def four_angles(values: Sequence[float]) -> tuple[float, float, float, float] | None:
    """``values`` [rad] as a tuple of four finite floats (the tuple itself when it is one), or
    ``None`` if they are not four finite numbers (a bad reading)."""
    try:
        a, b, c, d = values
        # x - x is 0.0 for a finite x, NaN for NaN and +-inf (a string raises TypeError)
        if a - a == 0.0 and b - b == 0.0 and c - c == 0.0 and d - d == 0.0:
            if type(values) is tuple and type(a) is type(b) is type(c) is type(d) is float:
                return values
            return (float(a), float(b), float(c), float(d))
    except (TypeError, ValueError):
        pass
    return None
