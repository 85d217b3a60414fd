"""What every service process shares: its Zenoh session, liveliness token, status publishing, a stop event
set by SIGTERM/SIGINT, and a router watch: a service whose router stays unreachable for
`transport.router_wait_s` stops by itself and says why; its HTTP endpoint (optima/probes.py) and process
set-up (optima/process.py) beside them. A service is `main(config, ctx) -> None`."""

from __future__ import annotations

import faulthandler
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import prometheus_client as prom
import zenoh

from optima.config import OptimaConfig
from optima.probes import Health, StatusView, start_http
from optima.process import keep_freed_memory, setup_logging, stop_on_signals
from optima.wire.codec import Rejections, Sender, WireError, decode, encode, messages_pb2
from optima.wire.keys import KeySpace, instance_name, publisher
from optima.wire.session import open_router, open_session
from optima.wire.telemetry import undeclared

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


def run_service(service: str, main: Callable[[OptimaConfig, ServiceContext], None], config: OptimaConfig,
                index: int = 0, resume: bool = False) -> None:
    keep_freed_memory()
    keys = KeySpace(config.run.name)
    sender = Sender(service, config.run.name, instance=instance_name(service, index, os.getpid(), int(time.time())))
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
