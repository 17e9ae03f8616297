"""The bench tools of the drivers: ``seagrip emulate``, ``calibrate``, ``scan`` and ``servo``
(one module each; :mod:`seagrip.drivers.cli` dispatches to them)."""
