"""Every mistake a user can make on the command line ends in one line naming it and a non-zero exit."""

import socket
import subprocess
import sys

import pytest
import torch

from optima.algos import make_learner
from optima.config import OptimaConfig, dump_config, from_dict
from optima.rl.checkpoint import save_checkpoint


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 20}, "algo": {"hidden": [8, 8]}})
    learner = make_learner(config, torch.device("cpu"))
    save_checkpoint(folder / "checkpoints", learner.modules, learner.optimizers, 1, {"config": dump_config(config)})
    (folder / "bad.yaml").write_text("run: [unclosed\n")
    return folder


BUSY = socket.socket()
BUSY.bind(("127.0.0.1", 0))
BUSY.listen()  # a port something else holds

CASES = {
    "train: the configured router port is taken": (["train", "--set", f"transport.router=tcp/127.0.0.1:"
                                                    f"{BUSY.getsockname()[1]}"], "cannot listen there"),
    "serve: router port 0 outside optima train": (["serve", "actor"], "port 0"),
    "eval: no checkpoint there": (["eval", "--checkpoint", "{run}/nowhere"], "no checkpoint at"),
    "eval: unknown --set key": (["eval", "--checkpoint", "{run}", "--set", "scenario.no_such=1"], "no_such"),
    "eval: --record into a missing folder": (["eval", "--checkpoint", "{run}", "--record", "{run}/no/x.mcap"],
                                            "does not exist"),
    "eval: zero episodes": (["eval", "--checkpoint", "{run}", "--episodes", "0"], "--episodes"),
    "train: unknown key": (["train", "--set", "learner.no_such=1"], "no_such"),
    "train: bad budget": (["train", "--budget", "soon"], "budget"),
    "train: missing config file": (["train", "--config", "{run}/missing.yaml"], "missing.yaml"),
    "train: malformed config file": (["train", "--config", "{run}/bad.yaml"], "not valid YAML"),
    "train: a run name that escapes the runs folder": (["train", "--name", "../escape"], "run.name"),
    "train: NaN in the config": (["train", "--set", "ppo.lr=.nan"], "ppo"),
    "train: unknown algorithm value": (["train", "--set", "algo.name=a2c"], "algo"),
    "render: unknown scenario key": (["render", "--set", "num_vehicle=3"], "num_vehicle"),
    "render: no checkpoint there": (["render", "--checkpoint", "{run}/nowhere"], "no checkpoint at"),
    "serve: missing config file": (["serve", "learner", "--config", "{run}/missing.yaml"], "missing.yaml"),
    "serve: no router at the configured endpoint": (["serve", "buffer", "--set", "transport.router=tcp/127.0.0.1:9"],
                                                    "cannot reach the Zenoh router"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_cli_error_is_one_line(run, case):
    args, expected = CASES[case]
    proc = subprocess.run([sys.executable, "-m", "optima.cli", *[a.format(run=run) for a in args]],
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "Warning" not in line]
    assert proc.returncode != 0, proc.stdout[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("error:") and expected in lines[0], proc.stderr
