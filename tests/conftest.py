import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from optima.algos import make_critic, make_policy, make_store
from optima.config import ScenarioConfig
from optima.sim.geometry import TURN_LEFT, TURN_RIGHT, TURN_STRAIGHT, build_intersection

# tests/compose builds an image and runs containers: `make test-compose` runs it, `make test` does not
collect_ignore = [] if os.environ.get("OPTIMA_TEST_COMPOSE") == "1" else ["compose"]


@pytest.fixture(scope="session")
def geo():
    return build_intersection(ScenarioConfig())


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def store_with_critic(config, seed: int = 0):
    """The configured buffer store with its critic over a fresh policy seeded `seed` (in the services: over the
    learner's newest weights)."""
    torch.manual_seed(seed)
    return make_store(config, make_critic(config, make_policy(config).eval()))


def route_id(geo, arm: int, lane: int, turn: str) -> int:
    turns = {"left": TURN_LEFT, "straight": TURN_STRAIGHT, "right": TURN_RIGHT}
    return geo.routes.route_of[arm, lane, turns[turn]]


class ForkedCli:
    """`optima` commands as real processes forked from tests/helpers/cli_server.py, which has imported the
    command line once: a subprocess.CompletedProcess per command, as `subprocess.run([python, -m, optima.cli,
    ...], capture_output=True, text=True)` gives, in a fraction of the start-up time. Not for benchmarks."""

    def __init__(self, folder):
        self.folder, self.count = Path(folder), 0
        server = Path(__file__).parent / "helpers" / "cli_server.py"
        self.proc = subprocess.Popen([sys.executable, str(server)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=Path(__file__).parents[1])
        assert self._read(120) == {"ready": True}

    def _read(self, timeout: float) -> dict:
        if not select.select([self.proc.stdout], [], [], timeout)[0]:
            raise TimeoutError(f"no answer from the CLI server in {timeout} s")
        line = self.proc.stdout.readline()
        assert line, f"the CLI server exited with {self.proc.wait()}"
        return json.loads(line)

    def __call__(self, argv, timeout: float = 120, cwd=None, env=None):
        self.count += 1
        out, err = self.folder / f"{self.count}.out", self.folder / f"{self.count}.err"
        request = {"argv": [str(a) for a in argv], "cwd": str(cwd or os.getcwd()), "env": dict(env or os.environ),
                   "stdout": str(out), "stderr": str(err)}
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        pid = self._read(30)["pid"]
        try:
            code = self._read(timeout)["returncode"]
        except TimeoutError:
            os.kill(pid, signal.SIGKILL)
            self._read(30)
            raise subprocess.TimeoutExpired(["optima", *request["argv"]], timeout) from None
        return subprocess.CompletedProcess(["optima", *request["argv"]], code, out.read_text(), err.read_text())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="session")
def forked_cli(tmp_path_factory):
    cli = ForkedCli(tmp_path_factory.mktemp("cli"))
    yield cli
    cli.close()
