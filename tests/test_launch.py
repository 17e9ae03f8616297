"""The one launcher of ``seagripd`` (:mod:`seagrip.clients.launch`, used by the tests, the
benchmarks and ``seagrip demo``): a free port, a real daemon process up and answering, its exit
status on SIGTERM, and a daemon that cannot start reported with its log instead of a hang."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest

from seagrip.clients.errors import NotConnected, SeagripError
from seagrip.clients.launch import DaemonProcess, free_port, seagripd_command


def test_free_port_is_bindable():
    port = free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_the_daemon_is_run_by_module_name_not_imported():
    cmd = seagripd_command("--rate", "500")
    assert cmd[1:] == ["-m", "seagrip.daemon.main", "--rate", "500"]


ROOT = os.geteuid() == 0  # a negative nice value needs root


def test_launch_waits_until_the_daemon_serves_runs_it_at_its_nice_value_and_stops_it_cleanly():
    daemon = DaemonProcess("--rate", "250", gripper_id="launch", nice=-7 if ROOT else None)
    assert daemon.endpoint == f"tcp/127.0.0.1:{daemon.port}"
    with daemon:
        assert daemon.info["id"] == "launch" and daemon.info["rate_hz"] == 250.0
        with daemon.gripper(timeout=2.0) as g:
            assert g.state()["phase"] in ("idle", "release")
        assert "seagripd" in daemon.output()  # its log is captured
        if ROOT:  # every thread at the nice value asked for
            pid = daemon.proc.pid
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            assert cmdline[1:3] == [b"-m", b"seagrip.daemon.main"]  # nice exec'd it: same pid
            threads = os.listdir(f"/proc/{pid}/task")
            assert len(threads) > 3  # the loop, zenoh's, the log sink
            for tid in threads:
                assert os.getpriority(os.PRIO_PROCESS, int(tid)) == -7, tid
        assert daemon.stop() == 0  # SIGTERM: a clean exit
    assert daemon.proc.returncode == 0


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (("--rate", "5"), "loop.rate_hz"),  # refused by the config
        (("--zenoh-config", "{bad}"), "zenoh.config_file"),  # refused by the zenoh config builder
    ],
)
def test_a_daemon_that_cannot_start_fails_fast_with_its_log(tmp_path, args, field):
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer", listen')
    t0 = time.monotonic()
    with pytest.raises(NotConnected) as err:
        DaemonProcess(*(a.format(bad=bad) for a in args), gripper_id="bad").start(timeout=40.0)
    assert time.monotonic() - t0 < 30.0  # noticed the exit, did not wait for the timeout
    message = str(err.value)
    assert "exited with status 2" in message and field in message, message
    assert isinstance(err.value, SeagripError)
