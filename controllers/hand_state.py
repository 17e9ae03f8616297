"""Gripper-level state from joint angles and torques: fingertip positions, aperture, grip force,
and the joint angles of a pre-shape with a given aperture.

Planar forward kinematics in the palm frame (x across the palm, y out of it, the palm face at
y = 0), on the link centre lines; the fingertip pad is where the distal link's centre line ends
(``distal_length - link_width / 2`` from the distal joint). Floats only: it runs every tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .params import GripperParams

Point = tuple[float, float]


def fingertips(params: GripperParams, q: Sequence[float]) -> tuple[Point, Point]:
    """The two fingertip pads' positions [m] in the palm frame, from joint angles ``q`` [rad]."""
    g = params.geometry
    l1, l2 = g.proximal_length, g.distal_length - g.link_width / 2
    out = []
    for finger, side in ((0, -1.0), (1, 1.0)):
        qp, qs = q[2 * finger], q[2 * finger] + q[2 * finger + 1]
        x = side * g.base_offset_x - side * (l1 * math.sin(qp) + l2 * math.sin(qs))
        y = g.base_y + l1 * math.cos(qp) + l2 * math.cos(qs)
        out.append((x, y))
    return out[0], out[1]


def aperture(params: GripperParams, tips: tuple[Point, Point]) -> float:
    """Distance [m] between the fingertip pad surfaces: between the two pads' centres, less one
    link width (half a width of link on either side); 0 when they touch or cross."""
    (x1, y1), (x2, y2) = tips
    return max(0.0, math.hypot(x2 - x1, y2 - y1) - params.geometry.link_width)


def grip_force(
    params: GripperParams, q: Sequence[float], tau: Sequence[float], tips: tuple[Point, Point]
) -> float:
    """Estimated squeeze force [N] between the fingertip pads, from the joint torques.

    Assumptions: quasi-static; each finger touches the object at its fingertip pad only, with a
    force in the finger plane; the tendons only pull, so a joint's net torque is its tendon torque
    less what its extension spring takes, and never below 0 (below, the joint rests on its stop).
    A finger whose distal joint is straight (within ``STRAIGHT`` of its open stop, where the stop
    or the tendon keeps it straight) acts as one rigid link: its pad force across the finger is
    the proximal net torque over the base-to-pad distance. A bent finger's pad force solves
    ``J(q)^T F = tau_net`` with the 2x2 fingertip Jacobian. The grip force is the mean over both
    fingers of that force's component toward the other pad, and never below 0.
    """
    (x1, y1), (x2, y2) = tips
    dx, dy = x2 - x1, y2 - y1
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return 0.0
    g = params.geometry
    l1, l2 = g.proximal_length, g.distal_length - g.link_width / 2
    total = 0.0
    for finger, side in ((0, -1.0), (1, 1.0)):
        ip, idist = 2 * finger, 2 * finger + 1
        tau_p = max(0.0, tau[ip] - _extension_torque(params, ip, q[ip]))
        tau_d = max(0.0, tau[idist] - _extension_torque(params, idist, q[idist]))
        tip_x, tip_y = tips[finger]
        base_x, base_y = side * g.base_offset_x, g.base_y
        if q[idist] - params.distal.lower < STRAIGHT:
            rx, ry = tip_x - base_x, tip_y - base_y  # one rigid link, base to pad
            r = math.hypot(rx, ry)
            nx, ny = -side * ry / r, side * rx / r  # across the finger, toward the centre
            fx, fy = tau_p / r * nx, tau_p / r * ny
        else:
            qp, qs = q[ip], q[ip] + q[idist]
            # J = d(tip)/d(qp, qd), columns (a, b) and (c, d); solve J^T F = tau
            a = -side * (l1 * math.cos(qp) + l2 * math.cos(qs))
            b = -(l1 * math.sin(qp) + l2 * math.sin(qs))
            c = -side * l2 * math.cos(qs)
            d = -l2 * math.sin(qs)
            det = a * d - b * c
            fx = (d * tau_p - b * tau_d) / det
            fy = (a * tau_d - c * tau_p) / det
        ux, uy = (dx / dist, dy / dist) if finger == 0 else (-dx / dist, -dy / dist)
        total += fx * ux + fy * uy
    return max(0.0, 0.5 * total)


STRAIGHT = 0.1  # [rad] a distal joint this close to its open stop counts as straight


def _extension_torque(params: GripperParams, index: int, q: float) -> float:
    """[N*m] the torque the tendon spends holding joint ``index`` against its extension spring."""
    joint = params.joint(index)
    return joint.extension_stiffness * (q - joint.extension_rest)


def preshape_angles(params: GripperParams, target: float) -> tuple[list[float], float]:
    """Joint angles [rad] of the symmetric pre-shape whose aperture is ``target`` [m] (distal
    joints straight), and the aperture actually reached (``target`` clamped between 0 and the
    aperture with the proximal joints at their open limits)."""
    lower = params.proximal.lower
    distal = params.distal.lower if params.distal.lower > 0.0 else 0.0

    def gap(qp: float) -> float:  # signed: it keeps shrinking once the pads cross
        (x1, _), (x2, _) = fingertips(params, (qp, distal, qp, distal))
        return x2 - x1 - params.geometry.link_width

    widest = gap(lower)
    if target >= widest:
        return [lower, distal, lower, distal], widest
    lo, hi = lower, params.proximal.upper
    for _ in range(60):  # bisection: the gap shrinks as the proximal joints flex, to 0
        mid = 0.5 * (lo + hi)
        if gap(mid) > target:
            lo = mid
        else:
            hi = mid
    qp = lo if target > 0.0 else hi
    return [qp, distal, qp, distal], max(0.0, gap(qp))


def holding_torques(params: GripperParams, q: Sequence[float]) -> list[float]:
    """[N*m] tendon torques that hold joint angles ``q`` against the extension springs."""
    return [max(0.0, _extension_torque(params, i, q[i])) for i in range(4)]
