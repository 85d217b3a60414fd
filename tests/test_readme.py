"""The README's command blocks run as written, in order, in a fresh copy of the repository.

Blocks marked `<!-- readme-test: foreground -->` must each exit 0; blocks marked `background` start
long-running services, which must still be alive (and have logged no error) after a few seconds."""

import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def blocks(kind: str) -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    found = re.findall(rf"<!-- readme-test: {kind} -->\n```bash\n(.*?)```", text, flags=re.S)
    return [[line for line in block.splitlines() if line.strip()] for block in found]


def wait_for_line(log: Path, text: str, proc: subprocess.Popen, timeout: float) -> bool:
    """Until the service's log shows `text` (or it exits, or the time is up)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if text in log.read_text():
            return True
        time.sleep(0.2)  # polling a log file: there is no event to wait on
    return text in log.read_text()


def test_readme_commands_work_as_written(tmp_path):
    work = tmp_path / "clone"
    patterns = shutil.ignore_patterns(".git", ".venv", "runs", "*.mcap", "*.gif")
    outputs = lambda folder, names: patterns(folder, names) | ({"experiments"} if Path(folder) == ROOT else set())
    shutil.copytree(ROOT, work, ignore=outputs)
    (work / ".venv").symlink_to(ROOT / ".venv")  # installed: `make install` finds it complete and does nothing
    (foreground,) = blocks("foreground")
    (background,) = blocks("background")
    script = "set -euo pipefail\n" + "\n".join(foreground) + "\n"
    proc = subprocess.run(["bash", "-c", script], cwd=work, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for name in ("quickstart.mcap", "quickstart.png", "quickstart.gif", "replay.gif", "runs/quickstart/eval.md"):
        assert (work / name).exists(), name
    env = {**os.environ, "PATH": f"{work / '.venv' / 'bin'}:{os.environ['PATH']}"}
    procs = []
    ready = ("router listening", "waiting for weights")  # what each service logs once it is up
    try:
        for line, expected in zip(background, ready):
            log = tmp_path / f"bg-{len(procs)}.log"
            procs.append(subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=work, env=env, stdout=open(log, "w"),
                                          stderr=subprocess.STDOUT, start_new_session=True))
            assert wait_for_line(log, expected, procs[-1], 60), log.read_text()[-2000:]
        for k, p in enumerate(procs):
            out = (tmp_path / f"bg-{k}.log").read_text()
            assert p.poll() is None and "error" not in out.lower(), out[-2000:]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=30)
