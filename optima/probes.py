"""A service's HTTP endpoint: Prometheus /metrics from its latest status (the telemetry table), and the
liveness and readiness probes (`Health`) that compose healthchecks and Kubernetes ask."""

from __future__ import annotations

import threading
import time

import prometheus_client as prom
import zenoh
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from optima.config import OptimaConfig
from optima.wire.telemetry import COUNTER, declared


class StatusView:
    """The Prometheus side of the telemetry table: every number of the service's latest status as
    `optima_<service>_<name>`, a counter or a gauge as the table declares it."""

    def __init__(self, service: str):
        self.service = service
        self.latest: dict[str, float] = {}

    def collect(self):
        for name, value in sorted(self.latest.items()):
            metric = declared(self.service, name)
            family = CounterMetricFamily if metric.kind == COUNTER else GaugeMetricFamily
            yield family(f"optima_{self.service}_{name}", metric.help, value=value)


class Health:
    """What the probes answer. Liveness: the main loop came round (`beat`) within the timeout. Readiness: live,
    a router connected, and the service says it serves (`ready`; until then `waiting_for` says on what)."""

    def __init__(self, session: zenoh.Session | None, liveness_timeout_s: float):
        self.session, self.timeout = session, liveness_timeout_s
        self.waiting_for = "starting"
        self._beat = time.monotonic()

    def beat(self) -> None:
        self._beat = time.monotonic()

    def ready(self) -> None:
        self.waiting_for = ""
        self.beat()

    def not_ready(self, waiting_for: str) -> None:
        self.waiting_for = waiting_for

    def live(self) -> tuple[bool, str]:
        quiet = time.monotonic() - self._beat
        if quiet > self.timeout:
            return False, f"main loop silent for {quiet:.0f} s (metrics.liveness_timeout_s={self.timeout:g})"
        return True, "live"

    def readiness(self) -> tuple[bool, str]:
        live, why = self.live()
        if not live:
            return False, why
        if self.session is not None and not any(True for _ in self.session.info.routers_zid()):
            return False, "no router connected"
        if self.waiting_for:
            return False, f"waiting for {self.waiting_for}"
        return True, "ready"


def serve_http(bind: str, port: int, registry: prom.CollectorRegistry, health: Health):
    """The service's HTTP endpoint (a daemon thread): /metrics (Prometheus), /livez and /readyz (200 or 503 with
    the reason as text), for Prometheus, compose healthchecks and Kubernetes probes."""
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0]
            if path == "/metrics":
                code, body, kind = 200, prom.generate_latest(registry), prom.CONTENT_TYPE_LATEST
            elif path in ("/livez", "/readyz"):
                ok, why = health.live() if path == "/livez" else health.readiness()
                code, body, kind = (200 if ok else 503), f"{why}\n".encode(), "text/plain; charset=utf-8"
            else:
                code, body, kind = 404, b"not found: /metrics, /livez, /readyz\n", "text/plain; charset=utf-8"
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args) -> None:  # probes every few seconds would flood the service's log
            pass

    server = ThreadingHTTPServer((bind, port), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True, name="http").start()
    return server


def start_http(config: OptimaConfig, name: str, registry: prom.CollectorRegistry, health: Health) -> int | None:
    """Start the endpoint on metrics.bind:metrics.port (-1: a free port); returns the port, None when off."""
    port = {-1: 0, 0: None}.get(config.metrics.port, config.metrics.port)
    if port is None:
        return None
    try:
        return serve_http(config.metrics.bind, port, registry, health).server_port
    except OSError as exc:
        raise SystemExit(f"error: {name}: cannot serve metrics on {config.metrics.bind}:{port} ({exc.strerror}); "
                         "set metrics.port to a free port, -1 for any, or 0 to disable") from None
