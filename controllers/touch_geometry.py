"""Touch geometry: planar forward kinematics of the two fingers, the test that they have closed
onto each other, and the room the closed hand still encloses, from joint angles alone [m, rad].

Fingers that touch each other do not make an empty hand: with the tips meeting in front of
it, the palm, the proximal and the distal links can enclose a caged object. :func:`could_hold`
answers the sequencer's question, "could an object of this width be in the hand?"."""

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


ROOM_GRID = 0.0015
"""[m] spacing of the points at which :func:`enclosed_room` measures the clearance."""


def enclosed_room(params: GripperParams, q) -> float:
    """[m] diameter of the largest disc that fits, clear of the links' width, in the region
    that the palm face and the links of both fingers (forward kinematics of ``q``) enclose.

    Measured on a grid of :data:`ROOM_GRID` over the region, and rounded up by the grid's
    half-diagonal, so the room is never under-estimated by the grid."""
    g = params.geometry
    (b1, k1), (_, t1) = finger_segments(params, q)[0]
    (b2, k2), (_, t2) = finger_segments(params, q)[1]
    palm = g.palm_face_y
    outline = np.array([(b1[0], palm), b1, k1, t1, t2, k2, b2, (b2[0], palm)])
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    xs = np.arange(lo[0], hi[0] + ROOM_GRID, ROOM_GRID)
    ys = np.arange(lo[1], hi[1] + ROOM_GRID, ROOM_GRID)
    px, py = (a.ravel() for a in np.meshgrid(xs, ys))
    inside = _inside(px, py, outline)
    if not inside.any():
        return 0.0
    px, py = px[inside], py[inside]
    clear = py - palm
    for a, b in ((b1, k1), (k1, t1), (b2, k2), (k2, t2)):
        clear = np.minimum(clear, _points_segment_distance(px, py, a, b) - g.link_width / 2)
    best = float(clear.max()) + ROOM_GRID / math.sqrt(2.0)
    return max(0.0, 2.0 * best)


def could_hold(params: GripperParams, q, width: float, gap: float) -> bool:
    """Whether an object ``width`` [m] wide could be in the hand at the joint angles ``q``:
    True unless the fingers have closed onto each other (:func:`fingers_closed` with ``gap``
    [m]) and the region they enclose with the palm (:func:`enclosed_room`) is narrower."""
    if not fingers_closed(params, q, gap):
        return True
    return enclosed_room(params, q) >= width


def _inside(px: np.ndarray, py: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Even-odd test of the points ``(px, py)`` against the closed polygon ``outline``."""
    inside = np.zeros(px.shape, dtype=bool)
    n = len(outline)
    for i in range(n):
        (xa, ya), (xb, yb) = outline[i], outline[(i + 1) % n]
        if ya == yb:
            continue
        crosses = (ya > py) != (yb > py)
        x_at = xa + (py - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (px < x_at)
    return inside


def _points_segment_distance(px: np.ndarray, py: np.ndarray, a, b) -> np.ndarray:
    """Distances [m] of the points ``(px, py)`` to the segment from ``a`` to ``b``."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    dx, dy = px - a[0], py - a[1]
    s = np.zeros_like(px) if length2 == 0 else np.clip((dx * ax + dy * ay) / length2, 0.0, 1.0)
    return np.hypot(dx - s * ax, dy - s * ay)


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
