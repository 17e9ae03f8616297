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
    if _segments_within(f1[1], f2[1], limit):
        return True
    # with the proximal axes near the centre line the proximal links can meet each other too
    pairs = ((f1[0], f2[1]), (f1[1], f2[0]), (f1[0], f2[0]))
    return any(_segments_within(a, b, limit) for a, b in pairs)


_MARGIN = 1e-9
"""[m] far above the rounding error of a distance between points within a kilometre."""


def _segments_within(s1, s2, limit: float) -> bool:
    """``_segment_distance(s1, s2) < limit``, answered sooner for segments whose bounding boxes
    lie more than ``limit + _MARGIN`` apart along x or y and that do not cross: no point of one
    is that close to the other, so their endpoint distances need not be computed (the crossing
    test runs as in :func:`_segment_distance`; any NaN takes the full computation)."""
    ((x1, y1), (x2, y2)), ((x3, y3), (x4, y4)) = s1, s2
    apart = limit + _MARGIN
    if (_beyond(x1, x2, x3, x4, apart) or _beyond(y1, y2, y3, y4, apart)) and not _crossing(
        x1, y1, x2, y2, x3, y3, x4, y4
    ):
        return False
    return _segment_distance(s1, s2) < limit


def _beyond(a1: float, a2: float, b1: float, b2: float, apart: float) -> bool:
    """The intervals spanned by ``a1, a2`` and by ``b1, b2`` are more than ``apart`` apart
    (every pairwise difference one way above it; False if any value is NaN)."""
    return (b1 - a1 > apart and b1 - a2 > apart and b2 - a1 > apart and b2 - a2 > apart) or (
        a1 - b1 > apart and a2 - b1 > apart and a1 - b2 > apart and a2 - b2 > apart
    )


def _crossing(x1, y1, x2, y2, x3, y3, x4, y4) -> bool:
    """The segments ``1-2`` and ``3-4`` cross: each one's endpoints lie on both sides of the
    other's line (orientations by cross products)."""
    d1 = (x4 - x3) * (y1 - y3) - (y4 - y3) * (x1 - x3)
    d2 = (x4 - x3) * (y2 - y3) - (y4 - y3) * (x2 - x3)
    d3 = (x2 - x1) * (y3 - y1) - (y2 - y1) * (x3 - x1)
    d4 = (x2 - x1) * (y4 - y1) - (y2 - y1) * (x4 - x1)
    return d1 * d2 < 0 and d3 * d4 < 0


def _segment_distance(s1, s2) -> float:
    """Distance [m] between two segments ``((x, y), (x, y))``: 0 if they cross, else the
    least endpoint-to-segment distance. (On unpacked floats, the helpers taking floats: this
    runs every few ticks of a grasp.)"""
    ((x1, y1), (x2, y2)), ((x3, y3), (x4, y4)) = s1, s2
    if _crossing(x1, y1, x2, y2, x3, y3, x4, y4):
        return 0.0
    return min(
        _point_segment_distance(x1, y1, x3, y3, x4, y4),
        _point_segment_distance(x2, y2, x3, y3, x4, y4),
        _point_segment_distance(x3, y3, x1, y1, x2, y2),
        _point_segment_distance(x4, y4, x1, y1, x2, y2),
    )


def _point_segment_distance(
    x: float, y: float, xa: float, ya: float, xb: float, yb: float
) -> float:
    """Distance [m] from the point ``(x, y)`` to the segment from ``a`` to ``b``."""
    ax, ay = xb - xa, yb - ya
    px, py = x - xa, y - ya
    length2 = ax * ax + ay * ay
    if length2 == 0:
        s = 0.0
    else:  # min(max(s, 0.0), 1.0) as conditionals (the same values, NaN included)
        s = (px * ax + py * ay) / length2
        s = 0.0 if s < 0.0 else s
        s = 1.0 if s > 1.0 else s
    return math.hypot(px - s * ax, py - s * ay)
