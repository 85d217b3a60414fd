"""What every service process shares: logging, its Zenoh session, liveliness token, an HTTP endpoint with
Prometheus metrics and the liveness/readiness probes (`Health`), status publishing, a stop event set by
SIGTERM/SIGINT, and a router watch: a service whose router stays unreachable for `transport.router_wait_s`
stops by itself and says why. A service is `main(config, ctx) -> None`."""

from __future__ import annotations

import faulthandler
import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import prometheus_client as prom
import zenoh
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from optima.config import OptimaConfig
from optima.wire.codec import Rejections, Sender, WireError, decode, encode, messages_pb2
from optima.wire.keys import KeySpace, publisher
from optima.wire.session import open_router, open_session
from optima.wire.telemetry import COUNTER, declared, undeclared

log = logging.getLogger("optima")


@dataclass
class ServiceContext:
    """Handles a service's loop needs; built by `run_service`, or by tests around a real session."""

    config: OptimaConfig
    session: zenoh.Session
    service: str
    index: int
    sender: Sender
    keys: KeySpace
    stop: threading.Event = field(default_factory=threading.Event)
    registry: prom.CollectorRegistry = field(default_factory=prom.CollectorRegistry)
    resume: bool = False
    extra: dict = field(default_factory=dict)
    failure: str = ""
    """why the service stopped by itself (empty when it was asked to stop)"""

    def __post_init__(self) -> None:
        self.periodic: list[threading.Thread] = []
        """the `every` threads: stopped and joined before the session closes"""
        self.health = Health(self.session, self.config.metrics.liveness_timeout_s)
        self.rejected = prom.Counter("optima_rejected_messages", "received messages dropped", ["kind", "reason"],
                                     registry=self.registry)
        self.rejections = Rejections(self.service, on_reject=lambda k, r: self.rejected.labels(k, r).inc())
        self._status_pub = publisher(self.session, self.keys, "status", service=self.service,
                                     instance=self.sender.instance)
        self.status_view = StatusView(self.service)
        self.registry.register(self.status_view)

    @property
    def max_bytes(self) -> int:
        return self.config.transport.max_message_bytes

    def receive(self, cls, sample):
        """Decode a received sample's payload as `cls`, or count and log the rejection and return None."""
        try:
            return decode(cls, sample.payload.to_bytes(), self.max_bytes, self.keys.run)
        except WireError as exc:
            self.rejections.record(cls.__name__, exc)
            return None

    def publish_status(self, state: str, counters: dict[str, float], policy_version: int = 0) -> None:
        """Telemetry for people and monitors (no service acts on another's status); every name is one the
        telemetry table (optima/wire/telemetry.py) declares for this service."""
        counters = {**counters, "rejected_messages": float(self.rejections.total)}
        if "metrics_port" in self.extra:
            counters["metrics_port"] = self.extra["metrics_port"]
        wrong = undeclared(self.service, counters)
        if wrong:
            raise ValueError(f"{self.service} reports telemetry its table does not declare: {wrong} "
                             "(optima/wire/telemetry.py)")
        self.status_view.latest = dict(counters)
        message = messages_pb2.ServiceStatus(header=self.sender.header(), state=state, counters=counters,
                                             policy_version=policy_version)
        self._status_pub.put(encode(message, self.max_bytes))

    def every(self, seconds: float, action: Callable[[], None]) -> threading.Thread:
        """Run `action` every `seconds` until stop (a daemon thread; waits on the stop event, not sleep). An
        action that raises is a bug of this service: it stops with the error as its failure, not silently."""
        def loop():
            while not self.stop.wait(seconds):
                try:
                    action()
                except Exception as exc:  # noqa: BLE001 (any: the service must not run on without it)
                    self.failure = f"{self.service} {self.index}: periodic {action.__name__} failed: {exc}"
                    log.exception(self.failure)
                    self.stop.set()
                    return

        thread = threading.Thread(target=loop, daemon=True, name=f"{self.service}-periodic")
        thread.start()
        self.periodic.append(thread)
        return thread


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


class PhaseClock:
    """CPU-seconds of the calling thread per phase of a service loop, kept in its counters as cpu_s_<phase>
    (what `optima bench pipeline` divides by the samples to say where a service's core-seconds go). The rest
    of the process's CPU is its other threads: the transport's, callbacks."""

    def __init__(self, counters: dict, *phases: str):
        self.counters = counters
        for phase in phases:
            counters[f"cpu_s_{phase}"] = 0.0
        self._phase, self._since = "", 0.0

    def __call__(self, phase: str) -> "PhaseClock":
        self._phase = phase
        return self

    def __enter__(self) -> None:
        self._since = time.thread_time()

    def __exit__(self, *_) -> None:
        self.counters[f"cpu_s_{self._phase}"] += time.thread_time() - self._since


class Backoff:
    """Waits on the stop event that double from `first` to `most` seconds: retries that fail at once (a Zenoh
    get with no route returns immediately) never become a busy loop."""

    def __init__(self, stop: threading.Event, first: float = 0.01, most: float = 1.0):
        self.stop, self.first, self.most, self.delay = stop, first, most, first

    def wait(self) -> None:
        self.stop.wait(self.delay)
        self.delay = min(2 * self.delay, self.most)

    def reset(self) -> None:
        self.delay = self.first


def watch_router(ctx: ServiceContext, interval: float = 1.0) -> threading.Thread:
    """Stop the service when no router has been connected for transport.router_wait_s (Zenoh reconnects by
    itself when the router comes back within that time)."""
    limit = ctx.config.transport.router_wait_s

    def loop():
        lost_at = None
        while not ctx.stop.wait(interval):
            if any(True for _ in ctx.session.info.routers_zid()):
                if lost_at is not None:
                    log.info("router reachable again after %.1f s", time.monotonic() - lost_at)
                lost_at = None
                continue
            if lost_at is None:
                lost_at = time.monotonic()
                log.warning("router %s unreachable; waiting up to %.0f s", ctx.config.transport.router, limit)
            elif time.monotonic() - lost_at >= limit:
                ctx.failure = (f"{ctx.service} {ctx.index}: router {ctx.config.transport.router} unreachable for "
                               f"{limit:.0f} s (transport.router_wait_s); exiting")
                log.error(ctx.failure)
                ctx.stop.set()

    thread = threading.Thread(target=loop, daemon=True, name=f"{ctx.service}-router-watch")
    thread.start()
    return thread


def stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set `stop`, from a thread: a Python handler runs between two bytecodes of the main
    thread, possibly inside `stop.set()`'s own lock (a second SIGTERM while the first is handled), and would
    deadlock there. The C-level handler writes the signal's number to a pipe; the thread reads it."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    signal.set_wakeup_fd(write_end)
    wanted = {signal.SIGTERM, signal.SIGINT}
    for sig in wanted:
        signal.signal(sig, lambda *_: None)

    def wait() -> None:
        while True:
            if any(number in wanted for number in os.read(read_end, 64)):
                stop.set()

    threading.Thread(target=wait, daemon=True, name="signals").start()


def exit_with_parent(parent: int) -> None:
    """Have the kernel send SIGTERM to this process when its parent dies (Linux PR_SET_PDEATHSIG), so no
    service outlives a launcher killed with -9; exits at once if that parent is already gone."""
    import ctypes

    pr_set_pdeathsig = 1
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0) != 0:
        raise SystemExit(f"error: prctl(PR_SET_PDEATHSIG) failed (errno {ctypes.get_errno()})")
    if os.getppid() != parent:  # it died before the request above took effect
        raise SystemExit(f"error: the launcher (pid {parent}) is gone; not starting")


def setup_logging(service: str, instance: str) -> None:
    logging.basicConfig(level=os.environ.get("OPTIMA_LOG_LEVEL", "INFO"), stream=sys.stderr,
                        format=f"%(asctime)s {service}/{instance} %(levelname)s %(message)s")


def run_router(config: OptimaConfig) -> None:
    """A Zenoh router on transport.router, for deployments where the launcher does not hold one."""
    if config.transport.router.endswith(":0"):
        raise SystemExit(f"error: transport.router {config.transport.router}: give the router a real port "
                         "(the run's config.yaml has the one optima train picked)")
    stop = threading.Event()
    stop_on_signals(stop)
    setup_logging("router", str(os.getpid()))
    try:
        router = open_router(config.transport, config.run.name)
    except zenoh.ZError as exc:
        raise SystemExit(f"error: router: cannot listen on {list(config.transport.listen) or config.transport.router}"
                         f" ({str(exc).splitlines()[0]})") from None
    health = Health(None, config.metrics.liveness_timeout_s)
    port = start_http(config, "router", prom.CollectorRegistry(), health)
    health.ready()
    log.info("router listening on %s (metrics port %s)", list(config.transport.listen) or config.transport.router,
             port or "off")
    while not stop.wait(min(10.0, config.metrics.liveness_timeout_s / 4)):
        health.beat()
    router.close()


def connect(config: OptimaConfig, service: str) -> zenoh.Session:
    """The service's session, waiting (with backoff) up to transport.router_wait_s for a router that is not up
    yet: under compose or Kubernetes nothing orders the starts."""
    started = time.monotonic()
    retry = Backoff(threading.Event(), first=0.1, most=2.0)  # no stop event exists before the session
    while True:
        try:
            return open_session(config.transport, user=service)
        except zenoh.ZError as exc:
            waited = time.monotonic() - started
            if waited + retry.delay > config.transport.router_wait_s:
                refused = " or it refused this service's credentials" if config.transport.authenticated else ""
                raise SystemExit(f"error: {service}: cannot reach the Zenoh router at {config.transport.router}"
                                 f"{refused} within {waited:.0f} s ({exc}); start it first (optima serve router "
                                 "--config ...) or set transport.router") from None
            if retry.delay == retry.first:
                log.warning("router %s not reachable yet; retrying for up to %.0f s", config.transport.router,
                            config.transport.router_wait_s)
            retry.wait()


def keep_freed_memory() -> bool:
    """Have glibc's allocator keep freed memory for reuse instead of handing it back to the kernel.

    By default a freed block of a few MB (one activation of an update) is unmapped or trimmed, and the next
    one page-faults on first touch: 14,000-37,000 minor faults per bf16 PPO update measured here, about a fifth
    of its time. Blocks up to 32 MB now come from the heap, which is trimmed only past 1 GiB free. False where
    the C library has no mallopt (musl)."""
    import ctypes
    import ctypes.util

    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(mallopt(m_mmap_threshold, 32 << 20)) and bool(mallopt(m_trim_threshold, 1 << 30))


def run_service(service: str, main: Callable[[OptimaConfig, ServiceContext], None], config: OptimaConfig,
                index: int = 0, resume: bool = False) -> None:
    keep_freed_memory()
    keys = KeySpace(config.run.name)
    sender = Sender(service, config.run.name, instance=f"{service}-{index}-{os.getpid()}-{int(time.time())}")
    setup_logging(service, sender.instance)
    if config.transport.router.endswith(":0"):
        raise SystemExit(f"error: transport.router {config.transport.router}: port 0 is resolved by `optima train`; "
                         "pass the run's config.yaml (runs/<name>/config.yaml) or a real endpoint")
    session = connect(config, service)
    ctx = ServiceContext(config=config, session=session, service=service, index=index, sender=sender, keys=keys,
                         resume=resume)
    try:
        port = start_http(config, f"{service} {index}", ctx.registry, ctx.health)
    except SystemExit:
        session.close()
        raise
    if port is not None:
        ctx.extra["metrics_port"] = float(port)
    stop_on_signals(ctx.stop)
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: every thread's stack to the log
    token = session.liveliness().declare_token(keys.alive(service, index, sender.instance))
    log.info("started (metrics port %s)", port or "off")
    watch_router(ctx)
    try:
        main(config, ctx)
    finally:
        log.info("stopping")
        # a main loop may end without the stop event (a learner rank whose peer left): set it, so no periodic
        # publish runs on a closed session (an exception there at interpreter exit aborts the process)
        ctx.stop.set()
        for thread in ctx.periodic:
            thread.join(timeout=10.0)
        token.undeclare()
        session.close()
    if ctx.failure:
        raise SystemExit(f"error: {ctx.failure}")
