"""What a service process sets up with its operating system: signals, a parent to die with, logging, the
allocator."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading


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
