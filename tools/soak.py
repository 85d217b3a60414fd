"""Chaos soak (`make soak`): the default run for --minutes, one random service killed -9 every --every minutes,
malformed messages sent with an actor's credential throughout. It passes when the run completes, every kill is a
reported restart, eval.json counts no lost samples or updates, no service log holds a traceback, and the
services' memory stays within 10 % of what it was after the warm-up. Writes OUT/soak.json; exits 1 on a failed
check. Usage: python tools/soak.py [--minutes 60] [--every 5] [--out runs/soak] [--seed 0]"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_faults import _monitor, children, serving, until  # noqa: E402

from optima.app.launcher import free_port  # noqa: E402
from optima.config import load_config  # noqa: E402
from optima.rl.checkpoint import latest_checkpoint, read_meta  # noqa: E402
from optima.wire.keys import KeySpace, publisher  # noqa: E402
from optima.wire.session import open_session  # noqa: E402

SERVICES = ("actor", "inference", "buffer", "learner")
SAMPLE_S = 5.0
MEMORY_SLACK = 0.10


def rss_mib(pids: list[int]) -> float:
    total = 0
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:  # gone between the listing and the read
            pass
    return total / 1024


def fuzz(transport, keys: KeySpace, stop: threading.Event, sent: list[int]) -> None:
    """Random bytes on the keys an actor may write (segments, episodes), about 50 a second."""
    session = open_session(transport, user="actor")
    rng = random.Random(1)
    targets = [publisher(session, keys, "segments"), publisher(session, keys, "episode")]
    while not stop.wait(0.02):
        targets[sent[0] % 2].put(rng.randbytes(rng.randint(0, 600)))
        sent[0] += 1
    session.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split(" Usage:")[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--every", type=float, default=5.0, help="minutes between kills")
    parser.add_argument("--out", type=Path, default=Path("runs/soak"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    name = f"soak{int(time.time())}"
    sets = [f"run.runs_dir={args.out}", f"run.name={name}", f"transport.router=tcp/127.0.0.1:{free_port()}",
            "run.max_restarts=1000"]
    config = load_config(None, sets)
    cmd = [sys.executable, "-m", "optima.cli", "train", "--budget", f"{args.minutes:g}m"]
    cmd += [part for s in sets for part in ("--set", s)]
    launcher = subprocess.Popen(cmd, stdout=open(args.out / f"{name}.log", "w"), stderr=subprocess.STDOUT)
    monitor = until(lambda: _monitor(config), 300, "the run's router")
    assert monitor.wait_for(lambda m: bool(serving(m, "learner")) and bool(serving(m, "actor")), 300)
    stop, sent = threading.Event(), [0]
    threading.Thread(target=fuzz, args=(load_config(str(args.out / name / "config.yaml")).transport,
                                        KeySpace(name), stop, sent), daemon=True).start()
    rng, kills, memory = random.Random(args.seed), [], []
    start = time.monotonic()
    next_kill, last_kill = start + 60 * args.every, start + 60 * (args.minutes - 1)
    while launcher.poll() is None:
        time.sleep(SAMPLE_S)
        now = time.monotonic()
        if all(children(launcher.pid, s) for s in SERVICES):  # training (not restarting one, not evaluating)
            memory.append((now - start, rss_mib(children(launcher.pid))))
        if next_kill <= now <= last_kill:
            service = rng.choice(SERVICES)
            found = children(launcher.pid, service)
            if found:
                os.kill(found[0], signal.SIGKILL)
                kills.append({"at_s": round(now - start), "service": service})
                print(f"{(now - start) / 60:5.1f} min  kill -9 {service}", flush=True)
            next_kill += 60 * args.every
    stop.set()
    monitor.close()
    run_dir = args.out / name
    evaluated = run_dir / "eval.json"  # absent when the run ended without its evaluation: a failed check
    report = json.loads(evaluated.read_text())["run"] if evaluated.exists() else {"failure": "no eval.json"}
    newest = latest_checkpoint(run_dir / "checkpoints")
    checkpointed = read_meta(newest).get("samples", 0.0) if newest is not None else 0.0
    warm = [mib for t, mib in memory if 60 * min(5.0, args.every) <= t < 60 * min(10.0, 2 * args.every)]
    trained = memory[-1][0] if memory else 0.0
    late = [mib for t, mib in memory if t >= trained - 60 * min(5.0, args.every)]
    baseline, final = (statistics.median(warm) if warm else 0.0), (statistics.median(late) if late else 0.0)
    expected = dict(Counter(f"{kill['service']}-0" for kill in kills))
    tracebacks = [p.name for p in (run_dir / "logs").glob("*.log") if "Traceback" in p.read_text(errors="replace")]
    checks = {
        "completed": launcher.returncode == 0 and not report["failure"],
        "every kill a reported restart": report.get("restarts") == expected,
        # a restarted learner resumes its count from its checkpoint: the run's total must not add it twice
        "samples counted once": abs(report.get("samples", -1.0) - checkpointed) <= 0.01 * checkpointed,
        "no lost samples": report.get("sequences_lost", 0) == 0 and report.get("agent_steps_lost", 0) == 0,
        "no lost updates": report.get("updates_lost", 0) == 0,
        "no tracebacks": not tracebacks,
        f"memory within {MEMORY_SLACK:.0%}": final <= (1 + MEMORY_SLACK) * baseline,
    }
    result = {"minutes": args.minutes, "every": args.every, "kills": kills, "fuzzed_messages": sent[0],
              "checkpointed_samples": checkpointed,
              "run": report, "memory_mib": {"after_warm_up": round(baseline), "at_the_end": round(final),
                                            "peak": round(max((m for _, m in memory), default=0))},
              "tracebacks": tracebacks, "checks": checks, "passed": all(checks.values())}
    (args.out / "soak.json").write_text(json.dumps(result, indent=2))
    width = max(len(k) for k in checks)
    for check, ok in checks.items():
        print(f"{check:<{width}}  {'ok' if ok else 'FAILED'}")
    print(f"{len(kills)} kills, {sent[0]:,} fuzzed messages, memory {baseline:.0f} -> {final:.0f} MiB; "
          f"{args.out / 'soak.json'}")
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
