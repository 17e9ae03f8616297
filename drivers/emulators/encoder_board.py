"""The pulley-encoder board as an slcan (Lawicel ASCII) adapter on a pseudo-terminal.

python-can's ``slcan`` interface opens the pty like a USB-CAN adapter: the emulator answers the
adapter commands (``C`` close, ``O`` open, ``L`` listen-only, ``S0``..``S8`` bitrate, ``V``/``v``
version, ``N`` serial number, ``F`` status flags) and, while the channel is open, sends one frame
per encoder at ``frame_rate`` in the layout of :mod:`seagrip.drivers.encoders`. Frames the host
transmits are acknowledged (``z``) and otherwise ignored: the board only talks.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from ..encoders import COUNTS_PER_REV, DEFAULT_BASE_ID, EncoderFrame, pack_frame
from ..errors import DriverConfigError
from .faults import EncoderFaults
from .pty import PtyPair
from .serving import ServingThread


class EncoderBoardEmulator(ServingThread):
    """Encoders ``encoder_ids`` on an slcan pty; ``channel`` is the path python-can opens."""

    def __init__(
        self,
        encoder_ids: Sequence[int],
        *,
        frame_rate: float = 1000.0,
        base_id: int = DEFAULT_BASE_ID,
        faults: EncoderFaults | None = None,
        link: str | None = None,
    ):
        """link: a stable path (symlink) to the pty to give python-can as ``channel`` (see
        :class:`~.pty.PtyPair`); None: the pty's own path."""
        if frame_rate <= 0:
            raise DriverConfigError("frame_rate", f"must be positive, got {frame_rate!r}")
        self.encoder_ids = list(encoder_ids)
        self.frame_rate = frame_rate
        self.base_id = base_id
        self.faults = faults or EncoderFaults()
        self._counts = {i: 0 for i in self.encoder_ids}  # [counts] 0..16383, set by the plant
        self._seq = {i: 0 for i in self.encoder_ids}
        self._last = {i: b"" for i in self.encoder_ids}
        self._restart_frames = {i: 3 for i in self.encoder_ids}  # "board restarted" bit
        self._pty = PtyPair(link)
        self.channel = self._pty.path
        self.pty_path = self._pty.pty_path
        self._open = False
        super().__init__()
        self._cmd = bytearray()
        self.frames_sent = 0
        self.frames_dropped = 0
        self.bitrate_code: str | None = None
        self.host_frames: list[tuple[int, bytes]] = []  # frames the host sent (id, data)

    # --- physics link -------------------------------------------------------------------------
    def set_counts(self, encoder_id: int, counts: int) -> None:
        self._counts[encoder_id] = int(counts) % COUNTS_PER_REV

    def set_angle(self, encoder_id: int, angle: float, zero: float = 0.0, sign: int = 1) -> None:
        """Set from a pulley angle [rad] through a mounting (zero [counts], sign)."""
        self.set_counts(encoder_id, round(zero + sign * angle * COUNTS_PER_REV / (2 * math.pi)))

    # --- lifecycle ----------------------------------------------------------------------------
    def _loops(self) -> list[tuple[Callable[[], None], str]]:
        return [(self._serve_commands, "slcan-cmd"), (self._stream, "slcan-tx")]

    def stop(self) -> None:
        super().stop()
        self._pty.close()

    # --- adapter commands ---------------------------------------------------------------------
    def _serve_commands(self) -> None:
        while not self._stop.is_set():
            data = self._pty.read_available(1024)
            if not data:
                continue
            self._cmd += data
            while b"\r" in self._cmd:
                line, _, rest = bytes(self._cmd).partition(b"\r")
                self._cmd = bytearray(rest)
                self._command(line.decode("ascii", "replace"))

    def _command(self, line: str) -> None:
        ok, bell = b"\r", b"\x07"
        if not line:
            self._pty.write_all(ok)
            return
        c = line[0]
        if c == "O" or c == "L":
            self._open = True
            self._pty.write_all(ok)
        elif c == "C":
            self._open = False
            self._pty.write_all(ok)
        elif c == "S" and len(line) == 2 and line[1] in "012345678" or c == "s":
            self.bitrate_code = line
            self._pty.write_all(ok)
        elif c == "V":
            self._pty.write_all(b"V1013\r")
        elif c == "v":
            self._pty.write_all(b"vSG01\r")
        elif c == "N":
            self._pty.write_all(b"NSG01\r")
        elif c == "F":
            self._pty.write_all(b"F00\r")
        elif c in "tT":
            try:
                id_len = 3 if c == "t" else 8
                can_id = int(line[1 : 1 + id_len], 16)
                dlc = int(line[1 + id_len])
                data = bytes.fromhex(line[2 + id_len : 2 + id_len + 2 * dlc])
            except ValueError:
                self._pty.write_all(bell)
                return
            self.host_frames.append((can_id, data))
            self._pty.write_all(b"z\r" if c == "t" else b"Z\r")
        elif c in "rR":
            self._pty.write_all(b"z\r" if c == "r" else b"Z\r")
        else:
            self._pty.write_all(bell)

    # --- frame stream -------------------------------------------------------------------------
    def _stream(self) -> None:
        period = 1.0 / self.frame_rate
        next_t = time.perf_counter()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                next_t = time.perf_counter()  # host stall: skip, do not burst
            if self._open:
                self._send_batch()

    def _send_batch(self) -> None:
        faults = self.faults
        out = bytearray()
        for eid in self.encoder_ids:
            if eid in faults.stalled:
                continue
            if eid in faults.frozen and self._last[eid]:
                out += self._last[eid]
                continue
            status = faults.status.get(eid, 0)
            if self._restart_frames[eid]:
                status |= 0x08
                self._restart_frames[eid] -= 1
            can_id, data = pack_frame(
                EncoderFrame(eid, self._counts[eid], status, self._seq[eid]), self.base_id
            )
            self._seq[eid] = (self._seq[eid] + 1) & 0xFF
            line = f"t{can_id:03X}{len(data)}{data.hex().upper()}\r".encode()
            self._last[eid] = line
            if faults.take_drop():
                self.frames_dropped += 1
                continue
            out += line
        if out:
            if faults.latency > 0:
                time.sleep(faults.latency)
            if self._pty.write_or_drop(bytes(out)):
                self.frames_sent += out.count(b"\r")
            else:
                self.frames_dropped += out.count(b"\r")
