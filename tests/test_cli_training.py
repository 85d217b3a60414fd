"""`optima train`, `eval --record`, `render --mcap` and `bench pipeline` as a user runs them."""

import csv
import json
import math
import re
import subprocess
import sys

import pytest
import torch
from PIL import Image

from optima.algos import REGISTERED, make_learner
from optima.config import dump_config, from_dict, OptimaConfig
from optima.rl.checkpoint import save_checkpoint
from optima.sim.metrics import PAPER_METRICS

TINY = ["--set", "scenario.num_vehicles=8", "--set", "scenario.horizon=60", "--set", "actor.num_envs=2",
        "--set", "actor.segment_horizon=16", "--set", "buffer.batch_sequences=16", "--set", "ppo.epochs=1",
        "--set", "algo.hidden=[32, 32]", "--set", "metrics.port=0", "--set", "run.eval_envs=2",
        "--set", "learner.compile=off"]  # a bench at the default budget would compile (tests/test_compile.py)


def without(args: list[str], setting: str) -> list[str]:
    """`args` less the `--set setting` pair."""
    at = args.index(setting)
    assert args[at - 1] == "--set", setting
    return args[:at - 1] + args[at + 1:]


def optima(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "optima.cli", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def test_train_writes_every_output(tmp_path):
    proc = optima("train", "--budget", "25s", "--name", "short", "--set", f"run.runs_dir={tmp_path}",
                  "--set", "run.eval_episodes=2", "--set", "run.select_checkpoints=3", "--set",
                  "run.select_window=1.0", "--set", "run.select_episodes=1", *TINY)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    run = tmp_path / "short"
    for name in ("config.yaml", "curves.csv", "eval.json", "eval.md", "eval.gif", "learning_curves.png",
                 "checkpoints/latest"):
        assert (run / name).exists(), name
    assert any((run / "tensorboard").iterdir())
    with open(run / "curves.csv", newline="") as f:  # the update's diagnostics, once the learner has updated
        updated = [r for r in csv.DictReader(f) if float(r["updates"]) > 0]
    assert updated, "no curves.csv row after an update"
    for curve in ("approx_kl", "clip_fraction", "log_std", "explained_variance", "lr", "entropy"):
        assert math.isfinite(float(updated[-1][curve])), curve
    report = json.loads((run / "eval.json").read_text())
    assert set(PAPER_METRICS) <= set(report["summary"])
    # the evaluated checkpoint is the best of up to 3 over the whole run (select_window 1), the last among them
    written = sorted(p.name for p in (run / "checkpoints").glob("update-*"))
    selection = [r["checkpoint"] for r in report["run"]["selection"]]
    assert len(selection) == min(3, len(written)) and selection[-1] == written[-1]
    assert report["run"]["checkpoint"] in selection
    assert "success" in proc.stdout and "episode_steps" in proc.stdout  # the evaluation table is printed


@pytest.mark.parametrize("algo", REGISTERED)
def test_eval_record_and_render_mcap(tmp_path, algo, forked_cli):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 40}, "algo": {"name": algo}})
    learner = make_learner(config, torch.device("cpu"))
    save_checkpoint(tmp_path / "checkpoints", learner.modules, learner.optimizers, 3,
                    {"config": dump_config(config)})
    mcap = tmp_path / "episodes.mcap"
    proc = forked_cli(["eval", "--checkpoint", str(tmp_path), "--episodes", "3", "--json", "--record", str(mcap)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["version"] == 3 and set(PAPER_METRICS) <= set(result["summary"])
    assert result["summary"]["episode_steps"]["mean"] == 40
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:  # Foxglove's own schemas beside ours, one message per step on each topic
        summary = make_reader(f).get_summary()
    schemas = {s.name for s in summary.schemas.values()}
    assert {"foxglove.SceneUpdate", "foxglove.FrameTransform", "optima.v1.SceneFrame"} <= schemas
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {"/scene": 40, "/tf": 40, "/optima/scene": 40}
    assert summary.statistics.message_start_time > 1_600_000_000 * 10**9  # real timestamps, not 1970
    gif = tmp_path / "episodes.gif"
    proc = forked_cli(["render", "--mcap", str(mcap), "--gif", str(gif), "--lidar", "0"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    with Image.open(gif) as img:
        assert img.n_frames == 20  # 40 steps, every second frame
    png = tmp_path / "policy.png"
    proc = forked_cli(["render", "--checkpoint", str(tmp_path), "--png", str(png), "--steps", "10"])
    assert proc.returncode == 0 and png.exists(), proc.stderr[-3000:]
    assert forked_cli(["render", "--checkpoint", str(tmp_path / "nowhere")]).stderr.startswith("error: no checkpoint")


def test_bench_pipeline_json(tmp_path):
    proc = optima("bench", "pipeline", "--json", "--seconds", "4", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("samples_per_s", "sim_plus_inference_samples_per_s", "learner_alone_samples_per_s",
                "discarded_fraction", "ratio", "updates_per_min", "rpc_p50_ms", "rpc_p99_ms",
                "batch_bytes_per_agent_step"):
        assert key in result, key
    assert result["samples_per_s"] > 0 and 0 <= result["discarded_fraction"] <= 1
    assert result["mean_version_gap"] >= 0
    split = result["paper_split"]  # the paper's split of the same config, measured in the same run
    assert split["config"]["learners"] == split["config"]["actors"] == split["config"]["inference"] == 2
    assert split["samples_per_s"] > 0 and 0 <= split["discarded_fraction"] <= 1 and split["mean_version_gap"] >= 0
    bottleneck = min(result["sim_plus_inference_samples_per_s"], result["learner_alone_samples_per_s"])
    assert abs(result["ratio"] - result["samples_per_s"] / bottleneck) < 1e-9
    # every core-second accounted for: each process's, the loop phases inside them, the parts alone
    per_process = result["cpu_s_per_1k_samples"]
    assert {"actor-0", "inference-0", "buffer-0", "learner-0", "router+monitor"} <= per_process.keys()
    assert all(v > 0 for v in per_process.values())
    phases = result["phase_cpu_s_per_1k_samples"]
    assert {"actor.sim", "actor.request", "inference.forward", "learner.update"} <= phases.keys()
    assert phases["actor.sim"] <= per_process["actor-0"] and phases["learner.update"] <= per_process["learner-0"]
    work = sum(result[f"{part}_cpu_s_per_sample"] for part in ("sim", "forward", "critic", "update"))
    assert result["critic_cpu_s_per_sample"] > 0  # PPO's values, computed in the buffer
    assert abs(result["bound_samples_per_s"] - result["cores"] / work) < 1e-6 * result["bound_samples_per_s"]
    assert 0 <= result["overhead_fraction"] < 1 and 0 <= result["idle_fraction"] <= 1
    assert result["loaded_bound_samples_per_s"] > 0 and result["loaded"]["update_cpu_s_per_sample"] > 0
    assert 0 < result["segment_bytes_per_agent_step"] and split["overhead_fraction"] < 1


def test_ctrl_c_stops_cleanly_with_a_final_checkpoint(tmp_path):
    import signal

    from optima.app.monitor import Monitor
    from optima.config import load_config

    run = tmp_path / "interrupted"
    args = ["train", "--budget", "10m", "--name", "interrupted", "--set", f"run.runs_dir={tmp_path}",
            "--set", "run.eval_episodes=4", *TINY]
    # started as a shell starts a background job, with SIGINT ignored: `kill -INT` must still stop it cleanly
    proc = subprocess.Popen([sys.executable, "-m", "optima.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert "OPTIMA run" in proc.stdout.readline()  # printed once the run folder and its config exist
        monitor = Monitor(load_config(str(run / "config.yaml")))
        try:
            assert monitor.wait_for(lambda m: m.summary()["updates"] >= 2, 120)
        finally:
            monitor.close()
        proc.send_signal(signal.SIGINT)
        seen = []
        for line in proc.stdout:  # a second Ctrl-C while it stops must not cut the shutdown short
            seen.append(line)
            if "interrupted" in line:
                proc.send_signal(signal.SIGINT)
                break
        rest, _ = proc.communicate(timeout=180)
        out = "".join(seen) + rest
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out[-3000:]
    assert "interrupted" in out and (run / "checkpoints" / "latest").exists() and (run / "eval.json").exists()
    assert "Traceback" not in out and "trained" in out  # and the summary line is in the scroll-back
    episodes = json.loads((run / "eval.json").read_text())["episodes"]
    assert len(episodes) == 4


def test_two_runs_at_once_pick_their_own_ports(tmp_path):
    """Two `optima train` on one host, neither choosing ports: both finish (router, rendezvous and metrics
    ports are picked free per run and written to each run's config.yaml)."""
    from optima.config import load_config

    args = ["train", "--budget", "20s", "--set", f"run.runs_dir={tmp_path}", "--set", "run.eval_episodes=2",
            *without(TINY, "metrics.port=0")]  # metrics stay on
    procs = [subprocess.Popen([sys.executable, "-m", "optima.cli", *args, "--name", f"twin{k}"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for k in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[-2000:] for o in outs]
    configs = [load_config(str(tmp_path / f"twin{k}" / "config.yaml")) for k in range(2)]
    assert configs[0].transport.router != configs[1].transport.router
    ports = [re.search(r"metrics \(/metrics, /livez, /readyz\) on 127.0.0.1: (.*)", o).group(1) for o in outs]
    assert ports[0] != ports[1]  # every service of both runs serves metrics, on ports of its own


def test_a_stochastic_evaluation_samples_and_repeats_with_its_seed(tmp_path):
    from optima.app.evaluate import evaluate, summarize

    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 40}})
    learner = make_learner(config, torch.device("cpu"))
    runs = [summarize(evaluate(learner.policy, config.scenario, 2, seed=5, progress=False, deterministic=d))
            for d in (True, False, False)]
    key = lambda s: (s["velocity_mean"]["mean"], s["acceleration"]["mean"])
    assert key(runs[1]) == key(runs[2]) and key(runs[0]) != key(runs[1])
