"""Signals for a foreground job (optima.process.Interrupts): a Ctrl-C or SIGTERM is raised only where the job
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
