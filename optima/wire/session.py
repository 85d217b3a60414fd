"""Zenoh connection options in one place: every service and test opens its session through here."""

from __future__ import annotations

import json

import zenoh

from optima.configtools import ConfigError
from optima.wire.config import TransportConfig
from optima.wire.access import access_control, dictionary, password
from optima.wire.tls import tls_settings


def zenoh_config(transport: TransportConfig, *, user: str | None = None, mode: str | None = None,
                 listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
    """Explicit endpoints, multicast scouting off, BLOCK wait raised, message size limit set; with
    transport.credentials, the user's password (a client) or the dictionary and access rules (the router)."""
    cfg = _base(transport)
    mode = mode or transport.mode
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    elif mode != "router":
        cfg.insert_json5("listen/endpoints", "[]")
    if connect is None and mode != "router":
        connect = [transport.router]
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    # a stalled receiver closes BLOCKed links after this long, and later puts vanish silently (facts.md)
    cfg.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                     str(transport.block_wait_before_close_ms * 1000))
    # larger messages vanish without error: keep Zenoh's limit above ours, so ours is the one that counts
    cfg.insert_json5("transport/link/rx/max_message_size", str(2 * transport.max_message_bytes))
    if transport.tls != "off":
        for key, value in tls_settings(transport.tls, router=mode == "router").items():
            cfg.insert_json5(key, json.dumps(value))
    if transport.authenticated:
        if transport.credentials == "generate":
            raise ConfigError("transport.credentials 'generate' is resolved by `optima train`; pass the run's "
                              "config.yaml (runs/<name>/config.yaml) or a credentials folder")
        if mode == "router":
            cfg.insert_json5("transport/auth/usrpwd", json.dumps({"dictionary_file": dictionary(
                transport.credentials)}))
        else:
            if user is None:
                raise ValueError("a session with credentials needs its user (the service it acts as)")
            cfg.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password(
                transport.credentials, user)}))
    return cfg


def _base(transport: TransportConfig) -> zenoh.Config:
    """transport.zenoh_config's file, or Zenoh's defaults."""
    if not transport.zenoh_config:
        return zenoh.Config()
    try:
        return zenoh.Config.from_file(transport.zenoh_config)
    except (zenoh.ZError, OSError) as exc:
        raise ConfigError(f"transport.zenoh_config {transport.zenoh_config}: not a readable Zenoh configuration "
                          f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None


def open_session(transport: TransportConfig, user: str | None = None, **kwargs) -> zenoh.Session:
    """A client session acting as `user` (a service name, or 'launcher' for monitors and tools)."""
    return zenoh.open(zenoh_config(transport, user=user, **kwargs))


def open_router(transport: TransportConfig, run: str) -> zenoh.Session:
    """A Python session in router mode listening on transport.listen (default: transport.router); with
    credentials, it admits only known users and applies run `run`'s access rules."""
    cfg = zenoh_config(transport, mode="router", listen=list(transport.listen) or [transport.router], connect=[])
    if transport.authenticated:
        cfg.insert_json5("access_control", json.dumps(access_control(run)))
    return zenoh.open(cfg)
