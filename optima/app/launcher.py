"""The embedded default deployment: every service a local process, a Zenoh router in this process.

`LocalDeployment` starts, stops and supervises service processes (a service that exits is restarted with
backoff, as compose and Kubernetes would; each is told to exit when this process dies); `optima.app.monitor`
follows them over Zenoh, `optima.app.curves` draws what it saw.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from optima.config import ConfigError, OptimaConfig, save_config
from optima.process import core_plan, pin_process
from optima.wire.access import generate_credentials
from optima.wire.session import open_router

START_ORDER = ("inference", "buffer", "learner", "actor")
STOP_ORDER = ("actor", "learner", "buffer", "inference")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]



@dataclass
class ServiceProcess:
    service: str
    index: int
    popen: subprocess.Popen
    log_path: Path

    @property
    def name(self) -> str:
        return f"{self.service}-{self.index}"

    @property
    def running(self) -> bool:
        return self.popen.poll() is None


class ServiceFailed(RuntimeError):
    """A service kept failing after its restarts; the message names it and its log."""


class LocalDeployment:
    """The four services as separate processes of this machine, talking through a local router."""

    def __init__(self, config: OptimaConfig, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.run_dir.chmod(0o700)  # checkpoints, logs and config are the owner's, as the transport's credentials are
        (self.run_dir / "logs").mkdir(exist_ok=True)
        if config.transport.credentials == "generate":  # a closed transport by default: fresh passwords per run
            folder = generate_credentials(self.run_dir / "credentials")
            config = dataclasses.replace(config, transport=dataclasses.replace(config.transport,
                                                                               credentials=str(folder.resolve())))
        self.config = config
        """the run's resolved config (with its credentials folder): what services and monitors must use"""
        self.config_path = self.run_dir / "config.yaml"
        save_config(self.config_path, config)
        self._cpus = sorted(os.sched_getaffinity(0))  # this process's, given back at close()
        self.cores = core_plan(config.run.cores, config.learner.instances, self._cpus)
        """run.cores: (the learner ranks' cores, every other process's), None where the kernel places them"""
        if self.cores is not None:
            pin_process(self.cores[1])  # the router's threads, which this process runs
        try:
            self.router = open_router(config.transport, config.run.name)
        except zenoh.ZError as exc:
            raise ConfigError(f"transport.router {config.transport.router}: cannot listen there ({exc}); choose a "
                              "free port, or port 0 to let optima train pick one") from None
        self.processes: dict[tuple[str, int], ServiceProcess] = {}
        self.restarts: dict[str, int] = {}
        """restarts after a failure, by instance name ('learner-0'), over the whole run"""
        self._exits: dict[str, list[float]] = {}  # by instance name: when it exited, within run.restart_window_s
        self.exited = threading.Event()
        """set when any service process exits (the supervisor waits on it)"""
        self._due: dict[tuple[str, int], float] = {}

    def counts(self) -> dict[str, int]:
        c = self.config
        return {"inference": c.inference.replicas, "buffer": 1, "learner": c.learner.instances,
                "actor": c.actor.instances}

    def spawn(self, service: str, index: int = 0, resume: bool = False) -> ServiceProcess:
        """Start one service process; it exits by itself when this process dies (`--parent`). Call it from
        the thread that will outlive the deployment (the kernel's parent-death signal follows that thread)."""
        log_path = self.run_dir / "logs" / f"{service}-{index}.log"
        cmd = [sys.executable, "-m", "optima.cli", "serve", service, "--config", str(self.config_path),
               "--instance", str(index), "--parent", str(os.getpid())] + (["--resume"] if resume else [])
        if self.config.metrics.port > 0:  # one host: the k-th process in start order gets metrics.port + k
            slots = [(s, i) for s in START_ORDER for i in range(self.counts()[s])]
            cmd += ["--set", f"metrics.port={self.config.metrics.port + slots.index((service, index))}"]
        if self.cores is not None:
            learner_cores, others = self.cores
            cmd += ["--cpus", ",".join(map(str, [learner_cores[index]] if service == "learner" else others))]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
        with open(log_path, "a") as log_file:
            popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)
        proc = ServiceProcess(service, index, popen, log_path)
        self.processes[(service, index)] = proc
        threading.Thread(target=lambda: (popen.wait(), self.exited.set()), daemon=True,
                         name=f"wait-{proc.name}").start()
        return proc

    def supervise(self, say=print) -> None:
        """Restart every service that exited, after a backoff that doubles per exit of it within
        run.restart_window_s; a learner rank that exits takes its group down and up with it (ranks cannot
        continue without each other). Raises ServiceFailed when an instance exits more than run.max_restarts
        times within that window."""
        self.exited.clear()
        run, now = self.config.run, time.monotonic()
        for key, proc in list(self.processes.items()):
            if proc.running or key in self._due:
                continue
            recent = [t for t in self._exits.get(proc.name, []) if now - t < run.restart_window_s] + [now]
            self._exits[proc.name] = recent
            if len(recent) > run.max_restarts:
                raise ServiceFailed(f"{proc.name} exited {len(recent)} times within {run.restart_window_s:g} s "
                                    f"(last exit code {proc.popen.returncode}, run.max_restarts={run.max_restarts}"
                                    f", run.restart_window_s={run.restart_window_s:g}); see {proc.log_path}")
            self.restarts[proc.name] = self.restarts.get(proc.name, 0) + 1
            delay = min(30.0, run.restart_backoff_s * 2 ** (len(recent) - 1))
            group = [key]
            if proc.service == "learner" and self.config.learner.instances > 1:
                group = [k for k in self.processes if k[0] == "learner"]
                for other in group:
                    self.stop(*other, timeout=5.0)
            for member in group:
                self._due[member] = now + delay
            say(f"{proc.name} exited ({proc.popen.returncode}); restart {len(recent)}/{run.max_restarts} in "
                f"{delay:.1f} s (log: {proc.log_path.relative_to(self.run_dir)})")
        for key, due in list(self._due.items()):
            if due <= now:
                del self._due[key]
                self.spawn(*key, resume=key[0] == "learner")

    def next_restart_in(self) -> float | None:
        """Seconds until the next scheduled restart, None when none is scheduled."""
        return max(0.0, min(self._due.values()) - time.monotonic()) if self._due else None

    def start_all(self, resume: bool = False) -> None:
        for service in START_ORDER:
            for index in range(self.counts()[service]):
                self.spawn(service, index, resume=resume and service == "learner")

    def stop(self, service: str, index: int, timeout: float = 60.0, kill: bool = False) -> int | None:
        proc = self.processes.get((service, index))
        if proc is None or not proc.running:
            return None if proc is None else proc.popen.returncode
        proc.popen.send_signal(signal.SIGKILL if kill else signal.SIGTERM)
        try:
            return proc.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.popen.kill()
            return proc.popen.wait()

    def stop_all(self, timeout: float = 60.0) -> None:
        """SIGTERM to every service at once (the buffer then releases a learner's pending request at once),
        then wait for each; what has not exited after `timeout` is killed."""
        self._due.clear()
        ordered = [p for service in STOP_ORDER for p in self.processes.values() if p.service == service]
        for proc in ordered:
            if proc.running:
                proc.popen.send_signal(signal.SIGTERM)
        for proc in ordered:
            self.stop(proc.service, proc.index, timeout=timeout)

    def failed(self) -> list[ServiceProcess]:
        return [p for p in self.processes.values() if not p.running and p.popen.returncode not in (0, -15)]

    def close(self) -> None:
        self.stop_all()
        self.router.close()
        if self.cores is not None:
            pin_process(self._cpus)  # the evaluation after training has every core again
