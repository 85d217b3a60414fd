"""What a process sets up with its operating system: signals (a service's and a foreground job's), a parent to
die with, logging, the allocator."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from typing import Callable


class Interrupts:
    """SIGINT and SIGTERM, noted by a thread instead of raised wherever the main thread happens to be: a Python
    handler runs between two bytecodes, possibly inside a lock's own handling (`threading.Event.wait`), where a
    KeyboardInterrupt leaves the lock broken (`RuntimeError: release unlocked lock`) and a handler that takes a
    lock can deadlock. The C-level handler writes the signal's number to a pipe (the wakeup fd); the thread reads
    it, sets `requested` and every `wake` event (to cut a wait short) and calls `on_signal(count)`. A foreground
    job asks at safe points: `check()` raises KeyboardInterrupt there. Entered from the main thread only."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, *wake: threading.Event, on_signal: Callable[[int], None] = lambda count: None):
        self.wake, self.on_signal = wake, on_signal
        self.requested, self.count = threading.Event(), 0

    def __enter__(self) -> "Interrupts":
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._previous_fd = signal.set_wakeup_fd(self._write)
        self._previous = {sig: signal.signal(sig, lambda *_: None) for sig in self.SIGNALS}
        self._thread = threading.Thread(target=self._listen, daemon=True, name="signals")
        self._thread.start()
        return self

    def _listen(self) -> None:
        while data := os.read(self._read, 64):  # empty once the write end is closed
            for number in data:
                if number in self.SIGNALS:
                    self.count += 1
                    self.requested.set()
                    for event in self.wake:
                        event.set()
                    self.on_signal(self.count)
        os.close(self._read)

    def check(self) -> None:
        if self.requested.is_set():
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        signal.set_wakeup_fd(self._previous_fd)
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        os.close(self._write)
        self._thread.join(timeout=1.0)


def stop_on_signals(stop: threading.Event) -> None:
    """For a service's whole life: SIGTERM and SIGINT set `stop` (from a thread: a handler inside `stop.set()`'s
    own lock, on a second signal, would deadlock there)."""
    Interrupts(stop).__enter__()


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


def core_plan(mode: str, learners: int, cores: list[int]) -> tuple[list[int], list[int]] | None:
    """run.cores as (the learner ranks' cores, one each, and every other process's), from the CPUs this
    process may use; None to leave the placement to the kernel (shared, or no core to spare)."""
    cores = sorted(cores)
    if mode == "shared" or len(cores) <= learners:
        return None
    return cores[len(cores) - learners:], cores[:len(cores) - learners]


def pin_process(cores: list[int]) -> None:
    """Every thread of this process onto `cores` (threads started later inherit it); raises SystemExit naming
    them where this process may not run there (a container's cpuset)."""
    for task in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(task), cores)
        except ProcessLookupError:  # a thread that ended meanwhile
            pass
        except OSError as exc:
            raise SystemExit(f"error: CPUs {','.join(map(str, cores))}: {exc.strerror} (this process may use "
                             f"{','.join(map(str, sorted(os.sched_getaffinity(0))))})") from None


def cpu_list(text: str) -> list[int]:
    """--cpus: CPU numbers, comma-separated, of this machine's (a launcher pinned apart from them may still
    place its children there)."""
    try:
        cpus = sorted({int(part) for part in text.split(",")})
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be CPU numbers separated by commas, e.g. 0,1, got {text!r}") from None
    count = os.cpu_count() or 1
    if not cpus or cpus[0] < 0 or cpus[-1] >= count:
        raise argparse.ArgumentTypeError(f"CPUs {text!r}: this machine has CPUs 0-{count - 1}")
    return cpus
