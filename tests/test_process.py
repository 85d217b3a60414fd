"""Process placement (run.cores: which CPUs each local service runs on), and signals for a foreground job
(optima.process.Interrupts): a Ctrl-C or SIGTERM is raised only where the job
asks, never inside a lock's handling (before: a SIGINT that landed in `threading.Event.wait` became
`RuntimeError: release unlocked lock` and the launcher died without its final checkpoint)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

CHILD = r"""
import signal, threading, traceback
from optima.process import Interrupts

wake, heard = threading.Event(), []
before = signal.getsignal(signal.SIGINT)
try:
    with Interrupts(wake, on_signal=heard.append) as interrupts:
        print("ready", flush=True)
        while True:
            wake.wait(0.0005)  # lock handling, the place a raised KeyboardInterrupt used to break
            wake.clear()
            interrupts.check()
except KeyboardInterrupt as exc:
    where = traceback.extract_tb(exc.__traceback__)[-1].name
    with Interrupts() as shutting_down:  # more signals while stopping are only counted
        print("raised in", where, flush=True)
        while shutting_down.count < 2:
            threading.Event().wait(0.01)
    print("heard", heard, "then", shutting_down.count, "restored", signal.getsignal(signal.SIGINT) is before)
"""


def test_a_signal_is_raised_where_the_job_asks_and_later_ones_are_counted():
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.2)
        child.send_signal(signal.SIGINT)
        assert child.stdout.readline().strip() == "raised in check"
        child.send_signal(signal.SIGTERM)
        time.sleep(0.1)
        child.send_signal(signal.SIGINT)
        out, _ = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0 and out.strip() == "heard [1] then 2 restored True", out


def test_the_core_plan_gives_each_learner_rank_a_core_of_its_own_or_leaves_placement_to_the_kernel():
    from optima.process import core_plan

    assert core_plan("learner_apart", 1, [1, 0]) == ([1], [0])
    assert core_plan("learner_apart", 2, [0, 1, 2, 3]) == ([2, 3], [0, 1])
    assert core_plan("learner_apart", 2, [0, 1]) is None  # no core left for the actor chain
    assert core_plan("shared", 1, [0, 1, 2]) is None


def _allowed(pid: int) -> set[frozenset[int]]:
    """The CPUs each thread of process `pid` may run on (their Cpus_allowed_list: "0-2,5")."""
    from pathlib import Path

    def cpus(text: str) -> frozenset[int]:
        spans = [part.split("-") for part in text.split(",")]
        return frozenset(c for span in spans for c in range(int(span[0]), int(span[-1]) + 1))

    return {cpus(next(line.split()[1] for line in (task / "status").read_text().splitlines()
                      if line.startswith("Cpus_allowed_list"))) for task in Path(f"/proc/{pid}/task").iterdir()}


def test_a_served_process_runs_every_thread_on_the_cpus_it_is_given(tmp_path):
    """`optima serve --cpus` (what the launcher passes under run.cores=learner_apart) pins the process before
    its transport's threads start, so they all inherit it; a CPU it may not use is a one-line error."""
    import os

    from optima.app.launcher import free_port

    first, cpu = min(os.sched_getaffinity(0)), max(os.sched_getaffinity(0))
    # started from a process pinned elsewhere, as the launcher's children are (their parent is on the others)
    proc = subprocess.Popen([sys.executable, "-m", "optima.cli", "serve", "router", "--cpus", str(cpu), "--set",
                             f"transport.router=tcp/127.0.0.1:{free_port()}", "--set", "transport.credentials=open"],
                            stderr=subprocess.PIPE, text=True, preexec_fn=lambda: os.sched_setaffinity(0, {first}))
    try:
        assert "router listening" in proc.stderr.readline()
        assert _allowed(proc.pid) == {frozenset({cpu})} and len(list(os.scandir(f"/proc/{proc.pid}/task"))) > 1
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    bad = subprocess.run([sys.executable, "-m", "optima.cli", "serve", "router", "--cpus", "4096"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "this machine has CPUs" in bad.stderr.strip().splitlines()[-1]


def test_the_local_deployment_pins_its_router_apart_from_the_learner_and_gives_the_cores_back(tmp_path):
    import os

    from optima.app.launcher import LocalDeployment, free_port
    from optima.config import load_config
    from optima.process import core_plan

    before = os.sched_getaffinity(0)
    plan = core_plan("learner_apart", 1, sorted(before))
    config = load_config(None, [f"run.runs_dir={tmp_path}", "run.cores=learner_apart",
                                f"transport.router=tcp/127.0.0.1:{free_port()}"])
    deployment = LocalDeployment(config, tmp_path / "run")
    try:
        assert deployment.cores == plan
        if plan is not None:
            assert _allowed(os.getpid()) == {frozenset(plan[1])}  # the router's threads too
    finally:
        deployment.close()
    assert _allowed(os.getpid()) == {frozenset(before)}
