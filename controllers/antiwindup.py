"""The last step of every integrating SEA-level law (the SEA modes and MIMO): the command
``base + integral`` clamped into what the servo can follow this tick, with an integrator that
stops winding while its command is held at a bound."""

from __future__ import annotations


def clamp_with_antiwindup(
    base: list[float],
    increment: list[float],
    integral: list[float],
    last: list[float],
    max_step: float,
    motor_min: float,
    motor_max: float,
) -> list[float]:
    """Four motor commands [rad]: ``base[i] + integral[i]`` clamped into
    ``[last[i] - max_step, last[i] + max_step]`` and into ``[motor_min, motor_max]``.

    ``integral`` [rad] is updated in place by ``increment`` [rad] (this tick's integral term),
    except for a command that would pass a bound in the direction the increment pushes
    (anti-windup). Returns a new list.
    """
    cmd = [0.0] * 4
    # plain comparisons, not min()/max(): the same values at a fraction of the cost
    for i in range(4):
        previous = last[i]
        low = previous - max_step
        if motor_min > low:
            low = motor_min
        high = previous + max_step
        if motor_max < high:
            high = motor_max
        b = base[i]
        held = integral[i]
        step = increment[i]
        wanted = b + held + step
        if not ((wanted > high and step > 0) or (wanted < low and step < 0)):
            integral[i] = held = held + step
        c = b + held
        if low > c:
            c = low
        cmd[i] = high if high < c else c
    return cmd
