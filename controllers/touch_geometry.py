"""Touch geometry: planar forward kinematics of the two fingers and the test that they have
closed onto each other (nothing of any size between them), from joint angles alone [m, rad]."""

from __future__ import annotations

import math

import numpy as np

from .params import GripperParams


def finger_segments(params: GripperParams, q: np.ndarray):
    """Planar forward kinematics: ``((base, knuckle), (knuckle, tip))`` per finger [m]."""
    g = params.geometry
    l1, l2 = g.proximal_length, g.distal_length - g.link_width / 2
    out = []
    for finger, side in ((0, -1.0), (1, 1.0)):
        qp, qd = q[2 * finger], q[2 * finger + 1]
        base = (side * g.base_offset_x, g.base_y)
        # positive angles flex toward the centre line (toward -side)
        knuckle = (base[0] - side * l1 * math.sin(qp), base[1] + l1 * math.cos(qp))
        tip = (knuckle[0] - side * l2 * math.sin(qp + qd), knuckle[1] + l2 * math.cos(qp + qd))
        out.append(((base, knuckle), (knuckle, tip)))
    return out


def fingers_closed(params: GripperParams, q: np.ndarray, gap: float) -> bool:
    """True when the links of the two fingers (forward kinematics of ``q``) come within ``gap``
    [m] of each other or cross: nothing of any size is between them."""
    f1, f2 = finger_segments(params, q)
    limit = gap + params.geometry.link_width
    # the distal links meet first; the proximal links only matter once those are close
    if _segment_distance(f1[1], f2[1]) < limit:
        return True
    # with the proximal axes near the centre line the proximal links can meet each other too
    pairs = ((f1[0], f2[1]), (f1[1], f2[0]), (f1[0], f2[0]))
    return any(_segment_distance(a, b) < limit for a, b in pairs)


def _segment_distance(s1, s2) -> float:
    (p1, p2), (p3, p4) = s1, s2
    if _segments_cross(p1, p2, p3, p4):
        return 0.0
    return min(
        _point_segment_distance(p1, p3, p4),
        _point_segment_distance(p2, p3, p4),
        _point_segment_distance(p3, p1, p2),
        _point_segment_distance(p4, p1, p2),
    )


def _segments_cross(p1, p2, p3, p4) -> bool:
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = orient(p3, p4, p1), orient(p3, p4, p2)
    d3, d4 = orient(p1, p2, p3), orient(p1, p2, p4)
    return d1 * d2 < 0 and d3 * d4 < 0


def _point_segment_distance(p, a, b) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    px, py = p[0] - a[0], p[1] - a[1]
    length2 = ax * ax + ay * ay
    s = 0.0 if length2 == 0 else min(max((px * ax + py * ay) / length2, 0.0), 1.0)
    return math.hypot(px - s * ax, py - s * ay)
