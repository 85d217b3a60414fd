"""Zenoh connection options in one place: every service and test opens its session through here."""

from __future__ import annotations

import json

import zenoh

from optima.config import TransportConfig


def zenoh_config(transport: TransportConfig, *, mode: str | None = None, listen: list[str] | None = None,
                 connect: list[str] | None = None) -> zenoh.Config:
    """Explicit endpoints, multicast scouting off, BLOCK wait raised, message size limit set."""
    cfg = zenoh.Config()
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
    return cfg


def open_session(transport: TransportConfig, **kwargs) -> zenoh.Session:
    return zenoh.open(zenoh_config(transport, **kwargs))


def open_router(transport: TransportConfig) -> zenoh.Session:
    """A Python session in router mode listening on transport.router (the local deployment's router)."""
    return zenoh.open(zenoh_config(transport, mode="router", listen=[transport.router], connect=[]))
