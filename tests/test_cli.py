"""The command line as a user runs it: real subprocesses, real files."""

import json
import subprocess
import sys

from PIL import Image


def run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "optima.cli", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def test_render_writes_png_and_gif(tmp_path):
    png, gif = tmp_path / "step.png", tmp_path / "episode.gif"
    proc = run("render", "--png", str(png), "--gif", str(gif), "--steps", "30", "--lidar", "0",
               "--set", "num_vehicles=16")
    assert proc.returncode == 0, proc.stderr
    assert Image.open(png).size == (640, 640)
    with Image.open(gif) as img:
        assert img.n_frames >= 10


def test_render_rejects_unknown_override(tmp_path):
    proc = run("render", "--png", str(tmp_path / "x.png"), "--set", "num_vehicle=3")
    assert proc.returncode != 0 and "unknown config key" in proc.stderr


def test_bench_sim_json_last_line():
    proc = run("bench", "sim", "--json", "--seconds", "0.5", "--reference-seconds", "1")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["agents"] == 40 and result["optima"]["threads"] == 1
    assert result["optima"]["num_envs"] in (1, 64)
    assert result["speedup"] == result["optima"]["agent_steps_per_s"] / result["highway_env"]["agent_steps_per_s"]
    assert result["highway_env"]["agent_steps_per_s"] > 0
    humans = result["human_traffic"]  # the human drivers' cost, beside the all-CAV scene in the same spell
    rates = humans["vehicle_steps_per_s"]
    assert humans["mixed_over_all_cav"] == rates["mixed"] / rates["all_cav"]
    assert rates["mixed"] > 0 and humans["human_vehicles"] > 0
    modes = result["crash_modes"]["by_workload"]  # both contact modes in both workloads, in the same run
    assert set(modes) == {"random", "route_follower"}
    for workload in modes.values():
        rate = workload["agent_steps_per_s"]
        assert set(rate) == {"rigid", "continue"} and min(rate.values()) > 0
        assert workload["rigid_over_continue"] == rate["rigid"] / rate["continue"]


def test_serve_router_carries_traffic_and_stops_on_sigterm(tmp_path):
    import signal
    import threading

    from optima.config import TransportConfig
    from optima.app.launcher import free_port
    from optima.wire.session import open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "optima.cli", "serve", "router", "--set",
                             f"transport.router={endpoint}", "--set", "transport.credentials=open"],
                            stderr=subprocess.PIPE, text=True)
    try:
        assert "router listening" in proc.stderr.readline()
        transport = TransportConfig(router=endpoint, credentials="open")  # an open router, as asked
        a, b = open_session(transport), open_session(transport)
        got = threading.Event()
        sub = b.declare_subscriber("optima/test/ping", lambda s: got.set())
        for _ in range(50):  # the subscription needs a moment to propagate through the router
            a.put("optima/test/ping", b"x")
            if got.wait(0.1):
                break
        assert got.is_set()
        sub.undeclare()
        a.close()
        b.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0


def test_bench_learner_compares_fp32_and_bf16_in_one_run():
    proc = run("bench", "learner", "--json", "--bf16", "--set", "scenario.num_vehicles=4", "--set",
               "algo.hidden=[16, 16]", "--set", "buffer.batch_sequences=8", "--set", "actor.segment_horizon=16",
               "--set", "ppo.epochs=1", "--set", "learner.compile=off")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(result["rounds"]["fp32"]) == len(result["rounds"]["bf16"]) == 3 and result["bf16_skipped"] is None
    assert result["bf16_speedup"] == result["bf16_samples_per_s"] / result["fp32_samples_per_s"] > 0
    assert result["compiled_samples_per_s"] == {} and "learner.compile off" in result["compile_skipped"]


def test_bench_learner_leaves_bf16_out_where_the_cpu_would_emulate_it_and_times_the_compiled_update(monkeypatch):
    from optima.app import bench_parts
    from optima.config import OptimaConfig, from_dict

    monkeypatch.setattr(bench_parts, "cpu_has_bf16_units", lambda: False)
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]},
                                      "buffer": {"batch_sequences": 8}, "actor": {"segment_horizon": 16},
                                      "ppo": {"epochs": 1}, "learner": {"compile": "on"}})
    result = bench_parts.bench_learner(config, rounds=1)
    assert result["bf16_samples_per_s"] is None and result["bf16_speedup"] is None
    assert "no bf16 matrix units" in result["bf16_skipped"] and list(result["rounds"]) == ["fp32", "fp32 compiled"]
    assert result["fp32_samples_per_s"] > 0 and result["compile_skipped"] is None
    assert result["compile_speedup"]["fp32"] == result["compiled_samples_per_s"]["fp32"] / result["fp32_samples_per_s"]


def test_bench_inference_times_the_parts_and_the_round_trip_through_real_processes():
    proc = run("bench", "inference", "--json", "--seconds", "1", "--set", "scenario.num_vehicles=4", "--set",
               "actor.num_envs=2", "--set", "algo.hidden=[16, 16]")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    parts = [result[f"{p}_ms"] for p in ("encode_request", "check_request", "forward", "encode_reply", "check_reply")]
    assert all(p > 0 for p in parts) and result["in_process_ms"] == sum(parts)
    assert result["round_trips"] >= 10 and 0 < result["round_trip_p50_ms"] <= result["round_trip_p99_ms"]
    assert result["transport_and_scheduling_p50_ms"] == result["round_trip_p50_ms"] - result["in_process_ms"]
    assert result["config"]["envs"] == 2 and result["config"]["vehicles"] == 4
    assert "round trip p50" in proc.stderr
