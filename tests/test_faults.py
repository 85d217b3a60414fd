"""Faults on a live run, as an operator would cause them: kill -9 of each service under `optima train`,
kill -9 and SIGTERM of the launcher, a standalone router killed and started again.

Real processes, real Zenoh on loopback. The tests wait on what the services report (status over Zenoh, files
they write), never on fixed sleeps; deadlines only bound the wait.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from optima.algos import make_store, record_schema
from optima.algos.schema import Dims
from optima.config import dump_config, load_config
from optima.app.bench_pipeline import cpu_seconds
from optima.app import launcher as launcher_module
from optima.app.launcher import LocalDeployment, ServiceFailed, ServiceProcess, free_port
from optima.app.monitor import Monitor
from optima.rl.checkpoint import latest_checkpoint, read_meta, read_published
from optima.services.buffer.journal import Journal
from optima.services.buffer.main import Ledger, store_again
from optima.wire.access import generate_credentials
from optima.wire.codec import VersionGate

WAIT = 120.0
TINY = {"scenario.num_vehicles": 8, "scenario.horizon": 60, "actor.num_envs": 2, "actor.segment_horizon": 16,
        "buffer.batch_sequences": 16, "ppo.epochs": 1, "algo.hidden": "[32, 32]", "metrics.port": 0,
        "run.eval_envs": 2, "run.eval_episodes": 2, "transport.status_interval_s": 0.2,
        "transport.query_timeout_s": 5.0, "learner.checkpoint_every": 10, "run.restart_backoff_s": 0.5}


def overrides(tmp_path: Path, name: str, **extra) -> list[str]:
    values = {**TINY, "run.runs_dir": str(tmp_path), "run.name": name,
              "transport.router": f"tcp/127.0.0.1:{free_port()}", **extra}
    return [f"{k}={v}" for k, v in values.items()]


def optima(args: list[str], sets: list[str], log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "optima.cli", *args]
    for s in sets:
        cmd += ["--set", s]
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT)


def launch(tmp_path: Path, name: str, budget: str = "300s", **extra):
    """`optima train` of a tiny run in the background: (its config, the launcher, a monitor on its router)."""
    sets = overrides(tmp_path, name, **extra)
    config = load_config(None, sets)
    launcher = optima(["train", "--budget", budget], sets, tmp_path / "train.log")
    return config, launcher, until(lambda: _monitor(config), WAIT, "the launcher's router")


def children(parent: int, service: str | None = None) -> list[int]:
    """Pids of the service processes started by launcher `parent` (their command line names it)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        args = [a.decode(errors="replace") for a in argv]
        if "serve" in args and "--parent" in args and args[args.index("--parent") + 1] == str(parent) \
                and (service is None or args[args.index("serve") + 1] == service):
            found.append(int(entry.name))
    return found


def until(condition, timeout: float, what: str):
    """Poll a condition of the outside world (processes, files) until it holds; fail naming it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


def serving(m: Monitor, service: str, exclude: set[str] = frozenset()) -> list:
    return [s for s in m.of(service) if s.state == "serving" and s.header.instance not in exclude]


def learner_version(m: Monitor) -> int:
    return max((s.policy_version for s in m.of("learner")), default=0)


def steady(monitor: Monitor, service: str, counter: str, seconds: float) -> float:
    """The value of a counter once the service has reported it unchanged for `seconds`."""
    seen = {"value": None, "since": 0.0}

    def held(m: Monitor) -> bool:
        value = next((s.counters.get(counter) for s in serving(m, service)), None)
        if value != seen["value"]:
            seen.update(value=value, since=time.monotonic())
        return value is not None and time.monotonic() - seen["since"] >= seconds

    assert monitor.wait_for(held, WAIT), f"{service} {counter} never settled"
    return seen["value"]


def test_each_service_killed_mid_run_is_restarted_and_what_was_lost_is_counted(tmp_path):
    run = tmp_path / "faults"
    # a budget the drill cannot outlast; Ctrl-C ends the run once the drill is done
    _, launcher, monitor = launch(tmp_path, "faults", budget="600s")
    try:
        assert monitor.wait_for(lambda m: learner_version(m) >= 3 and serving(m, "actor"), WAIT)
        old = {s.header.instance for s in monitor.of("actor") + monitor.of("inference")}

        # actor, then inference: each comes back, and the learner keeps receiving data
        for service in ("actor", "inference"):
            (pid,) = children(launcher.pid, service)
            os.kill(pid, signal.SIGKILL)
            version = learner_version(monitor)
            assert monitor.wait_for(lambda m: serving(m, service, old) and learner_version(m) >= version + 3, WAIT)

        # buffer: pause the learner so the queue fills and holds still, note what it holds, kill the buffer
        (learner,) = children(launcher.pid, "learner")
        os.kill(learner, signal.SIGSTOP)
        assert monitor.wait_for(lambda m: any(b.counters.get("accepting") == 0.0 for b in serving(m, "buffer")), WAIT)
        queued = steady(monitor, "buffer", "sequences_queued", seconds=1.5)
        assert queued > 0
        old_buffers = {s.header.instance for s in monitor.of("buffer")}
        (buffer,) = children(launcher.pid, "buffer")
        os.kill(buffer, signal.SIGKILL)
        os.kill(learner, signal.SIGCONT)
        assert monitor.wait_for(lambda m: serving(m, "buffer", old_buffers), WAIT)
        (successor,) = serving(monitor, "buffer", old_buffers)
        assert successor.counters["sequences_recovered"] == queued  # from the journal; before: counted lost
        version = learner_version(monitor)
        assert monitor.wait_for(lambda m: learner_version(m) >= version + 3, WAIT)

        # learner: freeze it; every version it published is saved (it saves, then publishes); kill it
        old_learners = {s.header.instance for s in monitor.of("learner")}
        os.kill(learner, signal.SIGSTOP)
        published = read_published(run / "checkpoints")["version"]
        newest = latest_checkpoint(run / "checkpoints")
        checkpointed = read_meta(newest)["version"] if newest is not None else 0
        assert checkpointed >= published > 0
        os.kill(learner, signal.SIGKILL)
        assert monitor.wait_for(lambda m: any(s.policy_version > published + 3
                                              for s in serving(m, "learner", old_learners)), WAIT)
        launcher.send_signal(signal.SIGINT)
        assert launcher.wait(timeout=300) == 0, (tmp_path / "train.log").read_text()[-3000:]
    finally:
        monitor.close()
        if launcher.poll() is None:
            launcher.kill()
    report = json.loads((run / "eval.json").read_text())["run"]
    assert report["restarts"] == {"actor-0": 1, "inference-0": 1, "buffer-0": 1, "learner-0": 1}
    assert report["sequences_lost"] == 0
    assert report["updates_lost"] == 0  # before: the updates published since the last periodic checkpoint
    assert not report["failure"] and report["interrupted"]
    evaluated = subprocess.run([sys.executable, "-m", "optima.cli", "eval", "--checkpoint", str(run), "--episodes",
                                "2", "--envs", "2", "--json"], capture_output=True, text=True, timeout=300)
    assert evaluated.returncode == 0, evaluated.stderr[-2000:]
    assert json.loads(evaluated.stdout.strip().splitlines()[-1])["version"] > published


def test_a_service_that_keeps_failing_ends_the_run_in_one_line_and_still_evaluates(tmp_path):
    _, launcher, monitor = launch(tmp_path, "failing", **{"run.max_restarts": 1})
    try:
        assert monitor.wait_for(lambda m: learner_version(m) >= 3 and serving(m, "actor"), WAIT)
        for _ in range(2):
            pid = until(lambda: children(launcher.pid, "actor"), WAIT, "a running actor")[0]
            os.kill(pid, signal.SIGKILL)
            until(lambda: pid not in children(launcher.pid, "actor"), WAIT, "the actor to be gone")
        assert launcher.wait(timeout=300) == 1
    finally:
        monitor.close()
        if launcher.poll() is None:
            launcher.kill()
    log = (tmp_path / "train.log").read_text()
    assert "error: actor-0 exited 2 times" in log and "logs/actor-0.log" in log and "Traceback" not in log
    report = json.loads((tmp_path / "failing" / "eval.json").read_text())["run"]
    assert report["failure"].startswith("actor-0 exited 2 times")


def test_exits_count_against_the_limit_and_the_backoff_only_within_the_restart_window(tmp_path, monkeypatch):
    """The supervisor's arithmetic on processes that have exited, with the clock in the test's hands: exits
    spread wider than run.restart_window_s restart after the first backoff every time and never end the run;
    max_restarts + 1 of them within it do."""
    sets = overrides(tmp_path, "window", **{"run.max_restarts": 2, "run.restart_backoff_s": 1.0,
                                            "run.restart_window_s": 600.0})
    deployment = LocalDeployment(load_config(None, sets), tmp_path / "window")
    clock, lines, spawned = [1000.0], [], []
    monkeypatch.setattr(launcher_module.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(deployment, "spawn", lambda service, index, resume=False: spawned.append(service))

    def exit_once() -> None:
        deployment.processes["actor", 0] = ServiceProcess("actor", 0, subprocess.Popen([sys.executable, "-c", ""]),
                                                          tmp_path / "window" / "logs" / "actor-0.log")
        deployment.processes["actor", 0].popen.wait()
        deployment.supervise(say=lines.append)

    try:
        for hour in range(5):  # once an hour: always the first backoff, never the end
            clock[0] = 1000.0 + 3600.0 * hour
            exit_once()
            assert lines[-1].startswith("actor-0 exited (0); restart 1/2 in 1.0 s"), lines[-1]
            clock[0] += 1.0
            deployment.supervise(say=lines.append)
        assert spawned == ["actor"] * 5 and deployment.restarts == {"actor-0": 5}
        clock[0] += 60.0  # a minute after the last: two exits within the window, the backoff doubled
        exit_once()
        assert lines[-1].startswith("actor-0 exited (0); restart 2/2 in 2.0 s"), lines[-1]
        clock[0] += 5.0
        deployment.supervise(say=lines.append)
        assert spawned == ["actor"] * 6
        clock[0] += 60.0  # the third within ten minutes is one more than max_restarts allows
        with pytest.raises(ServiceFailed, match=r"actor-0 exited 3 times within 600 s .*run.max_restarts=2"):
            exit_once()
    finally:
        deployment.router.close()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_no_service_outlives_its_launcher(tmp_path, how):
    _, launcher, monitor = launch(tmp_path, "orphans")
    try:
        assert monitor.wait_for(lambda m: learner_version(m) >= 2 and serving(m, "actor"), WAIT)
        assert len(children(launcher.pid)) == 4
    finally:
        monitor.close()
    launcher.send_signal(how)
    until(lambda: not children(launcher.pid), 10.0, "every service to exit")
    if how == signal.SIGTERM:  # exactly like Ctrl-C: clean stop, final checkpoint, evaluation
        assert launcher.wait(timeout=300) == 0
        assert (tmp_path / "orphans" / "eval.json").exists()
        assert "interrupted" in (tmp_path / "train.log").read_text()
    launcher.wait(timeout=60)


def test_what_the_buffer_held_when_its_launcher_was_killed_is_stored_again_when_the_run_resumes(tmp_path):
    """kill -9 of the launcher stops its services (they exit with it); the queue the buffer held then is not
    the run ending: it stays in the buffer's journal (and ledger), and the run's next buffer stores it again."""
    config, launcher, monitor = launch(tmp_path, "cut")
    try:
        assert monitor.wait_for(lambda m: learner_version(m) >= 2 and serving(m, "actor"), WAIT)
        (learner,) = children(launcher.pid, "learner")
        os.kill(learner, signal.SIGSTOP)  # the queue fills and holds still
        assert monitor.wait_for(lambda m: any(b.counters.get("accepting") == 0.0 for b in serving(m, "buffer")), WAIT)
        queued = steady(monitor, "buffer", "sequences_queued", seconds=1.5)
        assert queued > 0
    finally:
        monitor.close()
    services = children(launcher.pid)
    launcher.kill()
    launcher.wait(timeout=60)
    os.kill(learner, signal.SIGCONT)  # to take the SIGTERM its launcher's death sent
    until(lambda: not any(Path(f"/proc/{pid}").exists() for pid in services), 30.0, "every service to exit")
    ledger = tmp_path / "cut" / "buffer" / "held.f64"
    held_sequences, held_steps, lost_sequences, _ = np.fromfile(ledger, dtype="<f8")
    assert held_sequences == queued and held_steps > 0 and lost_sequences == 0
    assert "the launcher is gone" in (tmp_path / "cut" / "logs" / "buffer-0.log").read_text()
    # what the buffer of `optima train --resume` finds
    store = make_store(config)
    store_again(config, record_schema(config), Dims.of(config.scenario), store, VersionGate(100, "announced"),
                Journal(tmp_path / "cut" / "buffer" / "journal"))
    assert store.held() == (held_sequences, held_steps)
    next_ledger = Ledger(ledger)
    assert next_ledger.left == (held_sequences, held_steps)
    assert next_ledger.settle(*store.held()) == (0, 0) and next_ledger.lost["sequences_lost"] == 0


def test_services_ride_out_a_router_restart_and_leave_when_it_stays_away(tmp_path):
    sets = overrides(tmp_path, "router", **{"learner.dist_port": free_port(), "transport.router_wait_s": 10.0})
    config = load_config(None, sets)
    run = tmp_path / "router"
    run.mkdir()
    config = dataclasses.replace(config, transport=dataclasses.replace(
        config.transport, credentials=str(generate_credentials(run / "credentials"))))
    cfg_file = run / "config.yaml"
    cfg_file.write_text(dump_config(config))
    serve = lambda what: subprocess.Popen([sys.executable, "-m", "optima.cli", "serve", *what, "--config",
                                           str(cfg_file)], stdout=open(run / f"{what[0]}.log", "a"),
                                          stderr=subprocess.STDOUT)
    services = {name: serve([name]) for name in ("inference", "buffer", "learner", "actor")}
    router = serve(["router"])  # after the services: they wait for it (nothing orders starts under compose)
    monitor = None
    try:
        monitor = until(lambda: _monitor(config), WAIT, "the router")
        assert monitor.wait_for(lambda m: learner_version(m) >= 3, WAIT)
        monitor.close()
        router.kill()
        router.wait()
        cpu_before = {n: cpu_seconds(p.pid) for n, p in services.items()}
        started = time.monotonic()
        until(lambda: all("unreachable" in (run / f"{n}.log").read_text() for n in services), 30,
              "every service to notice the router is gone")
        cpu = {n: cpu_seconds(p.pid) - cpu_before[n] for n, p in services.items()}
        idle = time.monotonic() - started
        assert all(c < 0.5 * idle + 0.3 for c in cpu.values()), (cpu, idle)  # waiting, not spinning
        router = serve(["router"])
        monitor = until(lambda: _monitor(config), WAIT, "the router again")
        version = learner_version(monitor) if monitor.wait_for(lambda m: learner_version(m) > 0, WAIT) else 0
        assert monitor.wait_for(lambda m: learner_version(m) >= version + 3, WAIT), "training did not resume"
        monitor.close()
        monitor = None
        router.kill()
        router.wait()
        for name, proc in services.items():  # gone for longer than router_wait_s: each leaves, saying why
            assert proc.wait(timeout=60) != 0, name
            assert "unreachable for 10 s" in (run / f"{name}.log").read_text(), name
    finally:
        if monitor is not None:
            monitor.close()
        for proc in (router, *services.values()):
            if proc.poll() is None:
                proc.kill()


def _monitor(config):
    """A monitor on the run's router, with the run's own config (its generated credentials) once written."""
    saved = Path(config.run.runs_dir) / config.run.name / "config.yaml"
    if not saved.exists():
        return None
    try:
        monitor = Monitor(load_config(str(saved)))
    except zenoh.ZError:  # no router there yet
        return None
    if any(True for _ in monitor.session.info.routers_zid()):
        return monitor
    monitor.close()
    return None


