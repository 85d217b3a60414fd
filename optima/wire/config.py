"""The transport's config: Zenoh endpoints, credentials, TLS, message limits. The wire layer's own section,
importable without the rest of OPTIMA's config (which composes it as `transport`)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from optima.configtools import ConfigError, In, check_types

_ENDPOINT = re.compile(r"^(tcp|tls|quic|udp)/(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def check_endpoint(key: str, endpoint: str) -> None:
    """A Zenoh locator `proto/host:port` with a TCP/UDP port (0 only where a free one is picked)."""
    match = _ENDPOINT.match(endpoint)
    if not match or int(match.group(3)) > 65535:
        raise ConfigError(f"{key} must be a Zenoh endpoint like tcp/127.0.0.1:7447 (port 0-65535), got {endpoint!r}")


@dataclass(frozen=True)
class TransportConfig:
    """Zenoh session options shared by every service (one place, as in the zenoh-python examples)."""

    router: str = "tcp/127.0.0.1:0"
    """endpoint of the Zenoh router every service connects to (the launcher runs it locally); port 0 asks
    `optima train` to pick a free port (written into the run's config.yaml); any other port is used as given"""
    credentials: str = "generate"
    """Zenoh authentication and access control: 'generate' (optima train makes fresh passwords for this run
    under runs/<name>/credentials/, readable by you only, and writes the folder here in the run's
    config.yaml), a folder holding users.txt and <user>.password files (compose, Kubernetes secrets), or
    open for a transport without authentication (anyone who reaches the router can read and send anything)"""
    listen: tuple[str, ...] = ()
    """endpoints the router listens on (`optima serve router`, the local launcher's router); empty: the
    router endpoint itself. Under compose or Kubernetes e.g. tls/0.0.0.0:7447 while services connect to
    tls/router:7447"""
    tls: str = "off"
    """off, or a folder holding ca.pem (every service verifies the router with it) and, for the router,
    router.pem and router.key (`optima secrets --tls-host NAME` writes one); needs tls/ endpoints"""
    zenoh_config: str = ""
    """a Zenoh JSON5 configuration file every session starts from (shared memory, timeouts, mTLS, ...); the
    settings above are applied on top of it (docs/deployment.md lists which)"""
    mode: Literal["client"] = "client"
    """Zenoh mode of the services: client, each connected to the router only. Not peer: multicast scouting is
    off and services listen on no endpoint, so peers behind the router never receive each other's data (a
    training run made no sample in two minutes, with or without credentials)"""
    max_message_bytes: In[int, 1024, 2**31 - 1] = 64 * 1024 * 1024
    """largest message a service sends or accepts; larger received ones are dropped and counted"""
    block_wait_before_close_ms: In[int, 0, 3_600_000] = 60_000
    """how long a BLOCKed publisher waits for a stalled receiver before Zenoh closes the link"""
    query_timeout_s: In[float, 0, 3600, 'open'] = 10.0
    """timeout of one request (inference, batch, latest weights)"""
    status_interval_s: In[float, 0, 3600, 'open'] = 0.5
    """how often each service publishes its ServiceStatus"""
    router_wait_s: In[float, 0, 86_400, 'open'] = 60.0
    """how long a service waits (with backoff, never a busy loop) for a router that is gone before it exits"""
    max_version_jump: In[int, 1, 10**9] = 100
    """a policy version more than this past the newest one a receiver has seen is rejected as forged: the learner
    counts up by one per update and a restarted learner continues right after what it published, so only missed
    announcements (delivered DROP) open a gap. A plausible one taken too far ahead is undone once three versions in
    a row follow below it (wire.codec.VersionGate)"""

    @property
    def authenticated(self) -> bool:
        return self.credentials != "open"

    def __post_init__(self) -> None:
        if self.mode == "peer":
            raise ConfigError("transport.mode peer is not supported: services behind the router exchange data as "
                              "its clients only (peers would receive nothing); use client")
        check_types(self)
        check_endpoint("transport.router", self.router)
        for endpoint in self.listen:
            check_endpoint("transport.listen", endpoint)
        uses_tls = [e for e in (self.router, *self.listen) if e.startswith("tls/")]
        if self.tls != "off" and len(uses_tls) != 1 + len(self.listen):
            raise ConfigError(f"transport.tls is set, so transport.router and transport.listen must be tls/ "
                              f"endpoints, got {[self.router, *self.listen]}")
        if self.tls == "off" and uses_tls:
            raise ConfigError(f"transport: {uses_tls[0]} is a TLS endpoint but transport.tls is off (give the "
                              "folder with ca.pem)")
        if not self.tls:
            raise ConfigError("transport.tls must be off or a folder, got an empty value")
        if not self.credentials:
            raise ConfigError("transport.credentials must be generate, open or a folder, got an empty value")
        for key in ("query_timeout_s", "status_interval_s", "router_wait_s"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"transport.{key} must be > 0, got {getattr(self, key)}")
