"""``seagrip`` commands run in the test's own process, as the installed entry point runs them
(``sys.exit(main(argv))``): the same exit status, stdout and stderr, without an interpreter
start-up per command. The process itself (the entry point, SIGPIPE) stays tested by a few
subprocess runs of :data:`ENTRY_POINT`.
"""

from __future__ import annotations

import contextlib
import sysconfig
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from seagrip.clients.cli import main

# the console script pip installed for this interpreter (pyproject's [project.scripts])
ENTRY_POINT = Path(sysconfig.get_path("scripts")) / "seagrip"


@dataclass(frozen=True)
class Ran:
    """What a command left: its exit status and its output (subprocess.CompletedProcess's
    names)."""

    returncode: int
    stdout: str
    stderr: str


def seagrip(capsys: pytest.CaptureFixture[str], *args: str) -> Ran:
    """Run ``seagrip ARGS`` here; its exit status and what it printed."""
    capsys.readouterr()  # what came before is not this command's
    status = main(list(args))
    out = capsys.readouterr()
    return Ran(status, out.out, out.err)


@contextlib.contextmanager
def nothing_left_open(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[zenoh.Session]]:
    """Every zenoh session opened inside is closed at the end, and every (non-daemon) thread
    started inside ends within 5 s: a session or thread left running keeps pytest from exiting.
    Yields the sessions."""
    opened: list[zenoh.Session] = []
    real_open = zenoh.open

    def tracked(*args, **kwargs) -> zenoh.Session:
        session = real_open(*args, **kwargs)
        opened.append(session)
        return session

    monkeypatch.setattr(zenoh, "open", tracked)
    before = set(threading.enumerate())
    yield opened
    monkeypatch.setattr(zenoh, "open", real_open)
    assert all(s.is_closed() for s in opened), f"{len(opened)} opened, not all closed"
    started = [t for t in set(threading.enumerate()) - before if not t.daemon]
    for thread in started:  # zenoh's callback threads end just after their session closes
        thread.join(timeout=5.0)
    running = [t for t in started if t.is_alive()]
    assert running == [], running
