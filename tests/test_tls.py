"""TLS on the transport (compose and Kubernetes run it): `optima secrets --tls-host` writes a CA and the
router's certificate; a service that trusts the CA connects over tls/ with its credentials, and nothing
connects without the CA, in plain TCP, or to a name the certificate does not cover (real Zenoh on loopback)."""

import dataclasses
import json
import subprocess
import sys
import threading

import pytest
import zenoh

from optima.config import ConfigError, TransportConfig
from optima.app.launcher import free_port
from optima.wire.session import open_router, open_session, zenoh_config

RUN = "tls"


@pytest.fixture(scope="module")
def transport(tmp_path_factory):
    folder = tmp_path_factory.mktemp("deploy") / "secrets"
    out = subprocess.run([sys.executable, "-m", "optima.cli", "secrets", "--out", str(folder), "--tls-host",
                          "localhost"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    port = free_port()
    transport = TransportConfig(router=f"tls/localhost:{port}", listen=(f"tls/127.0.0.1:{port}",),
                                credentials=str(folder), tls=str(folder / "tls"))
    router = open_router(transport, RUN)
    yield transport
    router.close()


def test_the_router_key_is_private_and_secrets_are_kept_on_request(transport, tmp_path):
    from pathlib import Path

    tls = Path(transport.tls)
    assert (tls / "router.key").stat().st_mode & 0o777 == 0o600
    before = (Path(transport.credentials) / "users.txt").read_text()
    out = subprocess.run([sys.executable, "-m", "optima.cli", "secrets", "--out", transport.credentials,
                          "--tls-host", "localhost", "--keep"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "kept" in out.stdout
    assert (Path(transport.credentials) / "users.txt").read_text() == before


def test_services_talk_over_tls(transport):
    got = threading.Event()
    rx, tx = open_session(transport, user="buffer"), open_session(transport, user="actor")
    try:
        key = f"optima/{RUN}/segments"
        sub = rx.declare_subscriber(key, lambda s: got.set())
        for _ in range(100):
            tx.put(key, b"segment")
            if got.wait(0.1):
                break
        assert got.is_set()
        sub.undeclare()
    finally:
        rx.close()
        tx.close()


def _raw(endpoint: str, **settings) -> zenoh.Config:
    cfg = zenoh.Config()
    for key, value in {"mode": "client", "scouting/multicast/enabled": False, "listen/endpoints": [],
                       "connect/endpoints": [endpoint], **settings}.items():
        cfg.insert_json5(key, json.dumps(value))
    return cfg


def test_no_connection_without_the_ca_in_plain_tcp_or_to_another_name(transport):
    port = transport.router.rsplit(":", 1)[1]
    user = {"transport/auth/usrpwd": {"user": "actor", "password": open(f"{transport.credentials}/actor.password")
                                      .read().strip()}}
    ca = {"transport/link/tls/root_ca_certificate": f"{transport.tls}/ca.pem"}
    for cfg in (_raw(transport.router, **user),  # Mozilla's roots do not know our CA
                _raw(f"tcp/127.0.0.1:{port}", **user),
                _raw(f"tls/127.0.0.1:{port}", **user, **ca)):  # the certificate names localhost only
        with pytest.raises(zenoh.ZError):
            zenoh.open(cfg)
    zenoh.open(_raw(transport.router, **user, **ca)).close()  # the control: right CA, name and password


def test_tls_settings_are_checked(transport, tmp_path):
    with pytest.raises(ConfigError, match="transport.tls is set"):
        TransportConfig(router="tcp/localhost:7447", tls=transport.tls)
    with pytest.raises(ConfigError, match="transport.tls is off"):
        TransportConfig(router="tls/localhost:7447")
    with pytest.raises(ConfigError, match="ca.pem is missing"):
        zenoh_config(dataclasses.replace(transport, tls=str(tmp_path)), user="actor")


def test_a_zenoh_configuration_file_is_the_base_of_every_session(transport, tmp_path):
    base = tmp_path / "zenoh.json5"
    base.write_text('{ // comments are JSON5\n  "adminspace": {"enabled": true}, "queries_default_timeout": 1234 }\n')
    cfg = zenoh_config(dataclasses.replace(transport, zenoh_config=str(base)), user="actor")
    assert json.loads(cfg.get_json("queries_default_timeout")) == 1234
    assert json.loads(cfg.get_json("connect/endpoints")) == [transport.router]  # ours on top
    base.write_text("{ not json5")
    with pytest.raises(ConfigError, match="transport.zenoh_config"):
        zenoh_config(dataclasses.replace(transport, zenoh_config=str(base)), user="actor")
