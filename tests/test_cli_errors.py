"""Every mistake a user can make on the command line ends in one line naming it and a non-zero exit.

Each command is a real process, forked from one that has imported the command line once (`forked_cli`)."""

import hashlib
import json
import re
import shutil
import socket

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


def damage(folder, case: str) -> None:
    """Spoil the checkpoint in `folder` the way `case` says (what disks, copies and people do to files)."""
    ckpt = folder / "checkpoints" / "update-0000001"
    model = ckpt / "model.safetensors"
    meta = json.loads((ckpt / "meta.json").read_text())
    data = bytearray(model.read_bytes())
    if case == "flipped":
        data[-64:] = bytes(b ^ 0xFF for b in data[-64:])  # 64 bytes inside the last tensor
        model.write_bytes(bytes(data))
    elif case == "truncated":
        model.write_bytes(bytes(data[: len(data) // 2]))
    elif case == "empty":
        model.write_bytes(b"")
    elif case in ("bad_header", "wrong_architecture", "no_digest", "huge_model", "deep_model"):
        if case == "bad_header":
            model.write_bytes(b"\xff" * 64)
            meta["sha256"]["model.safetensors"] = hashlib.sha256(b"\xff" * 64).hexdigest()
        elif case == "wrong_architecture":
            assert "hidden:\n  - 8\n  - 8" in meta["config"]
            meta["config"] = meta["config"].replace("hidden:\n  - 8\n  - 8", "hidden:\n  - 16\n  - 16")
        elif case == "huge_model":  # 40 GB of layers: refused before anything is allocated
            meta["config"] = meta["config"].replace("hidden:\n  - 8\n  - 8", "hidden:\n  - 100000\n  - 100000")
        elif case == "deep_model":  # each layer within bounds, 200 of them: 13 GB
            meta["config"] = meta["config"].replace("hidden:\n  - 8\n  - 8", "hidden:\n" + "  - 4096\n" * 200)
        else:
            del meta["sha256"]
        (ckpt / "meta.json").write_text(json.dumps(meta))
    elif case == "meta_garbage":
        (ckpt / "meta.json").write_text("{not json")
    elif case == "dangling_latest":
        (folder / "checkpoints" / "latest").write_text("update-0000099")


DAMAGE = {"flipped": "sha256 does not match", "truncated": "sha256 does not match", "empty": "sha256 does not match",
          "bad_header": "not safetensors", "wrong_architecture": "does not fit this model",
          "no_digest": "no sha256", "huge_model": "algo.hidden must be in", "deep_model": "algo.hidden: at most 8 layers",
          "meta_garbage": "meta.json is unreadable", "dangling_latest": "dangling"}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_checkpoint_is_one_line(run, tmp_path, case, forked_cli):
    copy = tmp_path / "run"
    shutil.copytree(run / "checkpoints", copy / "checkpoints")
    damage(copy, case)
    for command in (["eval", "--checkpoint", str(copy), "--episodes", "1", "--envs", "1"],
                    ["render", "--checkpoint", str(copy), "--steps", "2", "--png", str(tmp_path / "x.png")]):
        proc = forked_cli(command)
        lines = [line for line in proc.stderr.splitlines() if line.strip() and "Warning" not in line]
        assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
        assert len(lines) == 1 and lines[0].startswith("error:") and DAMAGE[case] in lines[0], proc.stderr


LOG_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ ")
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
    "eval: a setting that changes the policy's sizes": (["eval", "--checkpoint", "{run}", "--set",
                                                         "scenario.num_vehicles=20"],
                                                        "scenario.num_vehicles=20 (trained with 4)"),
    "train: a negative actor seed": (["train", "--set", "actor.seed=-1"], "actor.seed must be in"),
    "train: more evaluation environments than memory holds": (["train", "--set", "run.eval_envs=100000"],
                                                               "run.eval_envs must be in"),
    "train: unknown key": (["train", "--set", "learner.no_such=1"], "no_such"),
    "train: bad budget": (["train", "--budget", "soon"], "budget"),
    "train: endless budget": (["train", "--budget", "infm"], "positive and finite"),
    "experiment: NaN budget": (["experiment", "run", "rules", "--budget", "nan", "--dir", "{run}"],
                               "positive and finite"),
    "experiment: no such experiment": (["experiment", "run", "table9", "--dir", "{run}"], "no experiment"),
    "experiment: report of a folder without results": (["experiment", "report", "{run}"], "no results.json"),
    "train: missing config file": (["train", "--config", "{run}/missing.yaml"], "missing.yaml"),
    "train: malformed config file": (["train", "--config", "{run}/bad.yaml"], "not valid YAML"),
    "train: a run name that escapes the runs folder": (["train", "--name", "../escape"], "run.name"),
    "train: NaN in the config": (["train", "--set", "ppo.lr=.nan"], "ppo"),
    "train: unknown algorithm value": (["train", "--set", "algo.name=a2c"], "algo"),
    "render: unknown scenario key": (["render", "--set", "num_vehicle=3"], "num_vehicle"),
    "render: no checkpoint there": (["render", "--checkpoint", "{run}/nowhere"], "no checkpoint at"),
    "serve: missing config file": (["serve", "learner", "--config", "{run}/missing.yaml"], "missing.yaml"),
    "train: checkpoint_every 0": (["train", "--set", "learner.checkpoint_every=0"], "checkpoint_every"),
    "train: a device that does not exist": (["train", "--set", "learner.device=tpu"], "learner.device"),
    "train: inference on a device that does not exist": (["train", "--set", "inference.device=tpu"],
                                                         "inference.device"),
    "train: a router port out of range": (["train", "--set", "transport.router=tcp/127.0.0.1:70000"],
                                          "transport.router"),
    "train: a router that is not an endpoint": (["train", "--set", "transport.router=localhost"], "transport.router"),
    "train: query timeout 0": (["train", "--set", "transport.query_timeout_s=0"], "query_timeout_s"),
    "train: services as Zenoh peers, which never receive each other's data": (
        ["train", "--set", "transport.mode=peer"], "transport.mode peer is not supported"),
    "train: negative learning rate": (["train", "--set", "ppo.lr=-0.001"], "ppo.lr"),
    "train: negative clip": (["train", "--set", "ppo.clip=-0.2"], "ppo"),
    "train: zero threads": (["train", "--set", "inference.threads=0"], "threads"),
    "train: infinite value": (["train", "--set", "learner.checkpoint_every_s=inf"], "checkpoint_every_s"),
    "train: resume a run that does not exist": (["train", "--resume", "--name", "never-ran", "--set",
                                                 "run.runs_dir={run}"], "no run 'never-ran'"),
    "train: a word YAML reads as a boolean": (["train", "--set", "transport.credentials=no"], "quote the word"),
    "eval: negative --envs": (["eval", "--checkpoint", "{run}", "--envs", "-1"], "--envs"),
    "serve: credentials to be generated, outside optima train": (["serve", "buffer", "--set",
                                                                   "transport.router=tcp/127.0.0.1:9"], "generate"),
    "serve: a credentials folder without the service's password": (
        ["serve", "buffer", "--set", "transport.router=tcp/127.0.0.1:9", "--set", "transport.credentials={run}"],
        "buffer.password"),
    "serve: no router at the configured endpoint": (["serve", "buffer", "--set", "transport.router=tcp/127.0.0.1:9",
                                                     "--set", "transport.credentials=open", "--set",
                                                     "transport.router_wait_s=1"],
                                                    "cannot reach the Zenoh router"),
    "train: a metrics port out of range": (["train", "--set", "metrics.port=70000"], "metrics.port"),
    "train: a listen endpoint that is not one": (["train", "--set", "transport.listen=[localhost]"],
                                                 "transport.listen"),
    "train: a TLS endpoint with TLS off": (["train", "--set", "transport.router=tls/127.0.0.1:7447"],
                                           "transport.tls is off"),
    "train: a rendezvous host that is not a host": (["train", "--set", "learner.dist_host=http://x"],
                                                    "learner.dist_host"),
    "serve: a TLS folder without ca.pem": (["serve", "buffer", "--set", "transport.router=tls/127.0.0.1:9", "--set",
                                            "transport.tls={run}", "--set", "transport.credentials=open"],
                                           "ca.pem is missing"),
    "serve: a Zenoh configuration file that is not one": (
        ["serve", "buffer", "--set", "transport.router=tcp/127.0.0.1:9", "--set", "transport.credentials=open",
         "--set", "transport.zenoh_config={run}/bad.yaml"], "transport.zenoh_config"),
    "serve router: its port is taken": (["serve", "router", "--set", "transport.credentials=open", "--set",
                                         f"transport.router=tcp/127.0.0.1:{BUSY.getsockname()[1]}"],
                                        "cannot listen"),
    "health: nothing answers on the port": (["health", "--set", "metrics.port=9"], "unreachable"),
    "health: no fixed port to probe": (["health"], "metrics.port"),
    "train: bf16 for an algorithm that does not have it": (["train", "--algo", "sac", "--set",
                                                            "learner.precision=bf16"], "learner.precision"),
    "train: bf16 inference for an algorithm that does not have it": (["train", "--algo", "ddpg", "--set",
                                                                      "inference.precision=bf16"],
                                                                     "inference.precision"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_cli_error_is_one_line(run, case, forked_cli):
    args, expected = CASES[case]
    proc = forked_cli([a.format(run=run) for a in args])
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "Warning" not in line
             and not LOG_LINE.match(line)]  # a service's own log lines (it may say it is waiting) are not errors
    assert proc.returncode != 0, proc.stdout[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("error:") and expected in lines[0], proc.stderr
