"""Access control and TLS with the shipped zenoh configs (deploy/): a real seagripd, real sessions.

* user/password + ACL (deploy/zenoh-acl.json5): wrong or missing credentials cannot even connect;
  an authenticated observer can watch but its commands never reach the daemon; an operator can.
* TLS (deploy/zenoh-tls.json5 with certificates made here by openssl): a TLS client with a
  certificate from the CA works, a plain-TCP client cannot reach the daemon.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import pytest
from helpers import acl_config, deployed_daemon

from seagrip.clients import Gripper
from seagrip.clients.errors import NotConnected, RequestTimeout

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


def test_wrong_credentials_cannot_command_with_access_control_on(tmp_path):
    config = acl_config(tmp_path)
    with deployed_daemon(
        "--zenoh-config", str(config), gripper_id="acl", user="operator", password="op-secret"
    ) as d:  # ready once the operator sees state
        for user, password in (("operator", "wrong"), ("intruder", "op-secret"), (None, None)):
            with pytest.raises(NotConnected):
                Gripper(
                    d.gripper_id, connect=d.endpoint, user=user, password=password, timeout=1.0
                ).open()
        with Gripper(
            d.gripper_id, connect=d.endpoint, user="observer", password="obs-secret", timeout=1.0
        ) as observer:
            assert observer.state(timeout=3.0)["phase"] == "idle"  # may watch
            assert observer.info()["driver"] == "sim"
            with pytest.raises(RequestTimeout):
                observer.set_sea(["torque"] * 4, [0.2] * 4, lease=1.0)
            with pytest.raises(RequestTimeout):
                observer.stop()
            time.sleep(0.1)
            s = observer.state()
            assert s["controller"] == "open" and s["phase"] == "idle"  # nothing reached the loop
        with Gripper(
            d.gripper_id, connect=d.endpoint, user="operator", password="op-secret", timeout=2.0
        ) as operator:
            reply = operator.set_sea(["torque"] * 4, [0.05] * 4, lease=0.2)
            assert reply["ok"] is True
            operator.wait_state(lambda s: s["controller"] == "sea", timeout=2.0)


# P-256 keys: what rustls takes, made in milliseconds (an RSA key takes a good fraction of a
# second of CPU)
EC_KEY = ("ec", "-pkeyopt", "ec_paramgen_curve:prime256v1")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def _make_certs(d: Path) -> None:
    _openssl(
        "req",
        "-x509",
        "-newkey",
        *EC_KEY,
        "-nodes",
        "-keyout",
        "ca-key.pem",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=seagrip-test-ca",
        cwd=d,
    )
    for name in ("seagripd", "client"):
        _openssl(
            "req",
            "-newkey",
            *EC_KEY,
            "-nodes",
            "-keyout",
            f"{name}-key.pem",
            "-out",
            f"{name}.csr",
            "-subj",
            "/CN=localhost",
            cwd=d,
        )
        (d / f"{name}.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
        _openssl(
            "x509",
            "-req",
            "-in",
            f"{name}.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca-key.pem",
            "-CAcreateserial",
            "-out",
            f"{name}.pem",
            "-days",
            "2",
            "-extfile",
            f"{name}.ext",
            cwd=d,
        )


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make certificates")
def test_tls_with_the_shipped_configs(tmp_path):
    tls = tmp_path / "tls"
    tls.mkdir()
    _make_certs(tls)
    server = tmp_path / "zenoh-tls.json5"
    server.write_text(
        (DEPLOY / "zenoh-tls.json5").read_text().replace("/etc/seagrip/tls", str(tls))
    )
    client = tmp_path / "client-tls.json5"
    client.write_text(
        (DEPLOY / "zenoh-client-tls.json5").read_text().replace("/etc/seagrip/tls", str(tls))
    )
    d = deployed_daemon(
        "--zenoh-config",
        str(server),
        gripper_id="tls",
        listen="tls/localhost:{port}",  # TLS instead of TCP
        config_file=client,
    )
    with d:
        assert d.endpoint == f"tls/localhost:{d.port}"
        with Gripper(d.gripper_id, connect=d.endpoint, config_file=str(client)) as g:
            assert g.info()["driver"] == "sim"
            assert g.state()["phase"] == "idle"
        with pytest.raises(NotConnected):
            Gripper(d.gripper_id, connect=f"tcp/127.0.0.1:{d.port}", timeout=1.0).open()
