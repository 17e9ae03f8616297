"""What people read: events in deg, mm, N*m and s with their units, beside the state block."""

from __future__ import annotations

from seagrip.clients.cli_format import aperture_text, format_event
from seagrip.clients.messages import Event


def test_events_show_degrees_and_millimetres_with_units():
    request = Event.from_wire(
        {"v": 1, "kind": "request", "t": 12.5, "seq": 7, "request": 2, "verb": "grasp",
         "distal_angle": 0.5235987756, "ratio": 0.5, "torque": 0.4}
    )  # fmt: skip
    line = format_event(request)
    assert "distal_angle 30.0 deg" in line and "torque 0.4 N*m" in line and "ratio 0.5" in line
    assert "0.5236" not in line and "[request 2]" in line
    reached = format_event(Event.from_wire({"kind": "pose_reached", "t": 1.0, "seq": 1,
                                            "aperture": 0.2525}))  # fmt: skip
    assert "aperture 252.5 mm" in reached and "0.2525" not in reached
    touch = format_event(Event.from_wire({"kind": "touch", "t": 1.0, "seq": 1, "t_grasp": 0.43,
                                          "q": [-0.19, 0.0, -0.19, 0.0],
                                          "tau": [0.17, 0.01, 0.17, 0.01]}))  # fmt: skip
    assert "q [-10.9, 0.0, -10.9, 0.0] deg" in touch and "tau [0.17, 0.01, 0.17, 0.01] N*m" in touch
    assert "t_grasp 0.43 s" in touch
    stalled = format_event(Event.from_wire({"kind": "stalled", "t": 1.0, "seq": 1,
                                            "joints": ["p1", "p2"]}))  # fmt: skip
    assert "joints p1,p2" in stalled


def test_an_aperture_of_zero_says_what_it_means():
    assert aperture_text(0.0772) == "77.2 mm"
    assert "enveloping" in aperture_text(0.0, grasped=True)
    assert "touch" in aperture_text(0.0, grasped=False)
