"""The four services as separate processes over real Zenoh on loopback (explicit endpoints, no multicast).

One deployment for the module, exercised in order: training runs, malformed messages are survived,
accounting is exact, actors restart, inference fails over, the learner resumes its version counter.
"""

import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import zenoh

from optima.config import OptimaConfig, from_dict
from optima.app.launcher import LocalDeployment, free_port
from optima.app.monitor import Monitor
from optima.rl.checkpoint import latest_checkpoint, read_meta
from optima.services.buffer.main import state_path
from optima.wire.codec import SCHEMA_VERSION, Sender, messages_pb2, tensor
from optima.wire.keys import KeySpace
from optima.wire.session import open_session

WAIT = 90.0


def tiny_config(tmp_path) -> OptimaConfig:
    return from_dict(OptimaConfig, {
        "scenario": {"num_vehicles": 8, "horizon": 120},
        "transport": {"router": f"tcp/127.0.0.1:{free_port()}", "query_timeout_s": 5.0, "status_interval_s": 0.2,
                      "max_message_bytes": 4 * 1024 * 1024},
        "actor": {"instances": 1, "num_envs": 2, "segment_horizon": 16},
        "inference": {"replicas": 2, "max_batch": 4},
        "buffer": {"batch_sequences": 16, "capacity_batches": 2.0, "max_version_gap": 4.0},
        "learner": {"instances": 1, "checkpoint_every": 5, "dist_port": free_port(), "compile": "off"},
        "algo": {"hidden": [32, 32]}, "ppo": {"epochs": 1, "minibatches": 2},
        "run": {"name": "itest", "runs_dir": str(tmp_path)}, "metrics": {"port": free_port()},
    })


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    config = tiny_config(tmp_path_factory.mktemp("runs"))
    deployment = LocalDeployment(config, Path(config.run.runs_dir) / config.run.name)
    config = deployment.config  # with the run's generated credentials
    monitor = Monitor(config)
    deployment.start_all()
    yield config, deployment, monitor
    monitor.close()
    deployment.close()


def learner_updates(m: Monitor) -> float:
    return max((s.counters.get("updates", 0.0) for s in m.of("learner")), default=0.0)


def test_training_runs_and_actors_act_with_new_versions(system):
    config, deployment, monitor = system
    assert monitor.wait_for(lambda m: learner_updates(m) >= 3, WAIT), deployment.failed()
    assert monitor.wait_for(lambda m: max((s.counters.get("policy_version", 0) for s in m.of("actor")),
                                          default=0) >= 2, WAIT)
    assert monitor.wait_for(lambda m: m.episode_count >= 1, WAIT)  # episode metrics flow


def test_metrics_and_probes_of_every_service(system):
    """One host, fixed metrics.port: the launcher gives the k-th process in start order port + k; each answers
    /metrics, /livez and, once training flows, /readyz; an unknown path is a 404."""
    config, deployment, monitor = system
    assert monitor.wait_for(lambda m: learner_updates(m) >= 1, WAIT)
    base = f"http://127.0.0.1:{config.metrics.port}"
    with urllib.request.urlopen(f"{base}/metrics", timeout=10) as r:  # inference-0 starts first
        assert "optima_inference_requests_total" in r.read().decode()
    order = [(s, i) for s in ("inference", "buffer", "learner", "actor") for i in range(deployment.counts()[s])]
    for k, (service, index) in enumerate(order):
        port = config.metrics.port + k
        for probe in ("livez", "readyz"):
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/{probe}", timeout=10) as r:
                assert r.status == 200, (service, index, probe)
        assert subprocess.run([sys.executable, "-m", "optima.cli", "health", "--set", f"metrics.port={port}"],
                              capture_output=True, timeout=60).returncode == 0, (service, index)
    with pytest.raises(urllib.error.HTTPError) as missing:
        urllib.request.urlopen(f"{base}/nothing", timeout=10)
    assert missing.value.code == 404


def test_malformed_messages_are_counted_and_survived(system):
    config, deployment, monitor = system
    keys = KeySpace(config.run.name)
    session = open_session(config.transport, user="actor")  # a forger holding an actor's credential
    try:
        before = monitor.total("buffer", "rejected_messages")
        updates = learner_updates(monitor)
        pub = session.declare_publisher(keys.key("segments"), congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(b"\x08\x96\x01 not a segment")  # does not parse
        old = messages_pb2.TrajectorySegment(header=Sender("actor", config.run.name).header())
        old.header.schema_version = SCHEMA_VERSION + 1
        pub.put(old.SerializeToString())  # another schema version
        pub.put(b"\x00" * (config.transport.max_message_bytes + 1))  # too large
        bad_shapes = messages_pb2.TrajectorySegment(header=Sender("actor", config.run.name).header(), algo="ppo")
        bad_shapes.agent["reward"].CopyFrom(tensor(np.zeros((4, 8), np.float32)))
        bad_shapes.agent["observation"].CopyFrom(tensor(np.zeros((3, 8, 93), np.float32)))
        pub.put(bad_shapes.SerializeToString())  # fields missing, shapes off the schema
        replies = list(session.get(keys.infer(0), payload=b"garbage", timeout=5.0))
        assert replies and replies[0].err is not None
        assert monitor.wait_for(lambda m: m.total("buffer", "rejected_messages") >= before + 4, WAIT)
        assert monitor.wait_for(lambda m: m.total("inference", "rejected_messages") >= 1, WAIT)
        assert monitor.wait_for(lambda m: learner_updates(m) >= updates + 2, WAIT)  # still training
    finally:
        session.close()


def test_accounting_is_exact(system):
    config, deployment, monitor = system
    deployment.stop("actor", 0)  # graceful: its last status is sent after its last segment

    def settled(m: Monitor) -> bool:
        actors = m.of("actor")
        buffers = m.of("buffer")
        if not buffers or not actors or any(a.state != "stopping" for a in actors):
            return False
        c = buffers[0].counters
        return (c["segments_received"] == m.total("actor", "segments_published")
                and c["sequences_received"] == m.total("actor", "sequences_published"))

    assert monitor.wait_for(settled, WAIT)
    c = monitor.of("buffer")[0].counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]
    assert c["sequences_served"] > 0


def test_killed_actor_is_replaced_and_training_goes_on(system):
    config, deployment, monitor = system
    deployment.spawn("actor", 0)
    assert monitor.wait_for(lambda m: any(a.state == "serving" and a.counters.get("agent_steps", 0) > 0
                                          for a in m.of("actor")), WAIT)
    deployment.stop("actor", 0, kill=True)
    updates = learner_updates(monitor)
    deployment.spawn("actor", 0)
    assert monitor.wait_for(lambda m: learner_updates(m) >= updates + 3, WAIT)
    assert len({a.header.instance for a in monitor.of("actor")}) == 3  # three distinct actor instances


def test_actor_fails_over_when_an_inference_replica_dies(system):
    config, deployment, monitor = system
    deployment.stop("inference", 1, kill=True)
    live = [a for a in monitor.of("actor") if a.state == "serving"]
    steps = max(a.counters["agent_steps"] for a in live)
    assert monitor.wait_for(lambda m: max(a.counters["agent_steps"] for a in m.of("actor")) > steps + 2000, WAIT)
    deployment.spawn("inference", 1)


def test_learner_resumes_its_version_counter(system):
    config, deployment, monitor = system
    assert deployment.stop("learner", 0) == 0
    meta = read_meta(latest_checkpoint(deployment.run_dir / "checkpoints"))
    version = meta["version"]
    assert version >= 3 and meta["algo"] == "ppo"
    assert meta["samples"] > 0 and meta["seconds"] > 0 and meta["updates"] >= version
    deployment.spawn("learner", 0, resume=True)
    assert monitor.wait_for(lambda m: max((s.policy_version for s in m.of("learner")), default=0) >= version + 2,
                            WAIT)
    newest = [s for s in monitor.of("learner") if s.state == "serving"]
    assert newest and min(s.policy_version for s in newest) >= version
    # the budget goes on from the checkpoint (its schedules read these), it does not start over
    assert newest[0].counters["samples"] > meta["samples"]


def test_buffer_owns_and_restores_its_statistics(system):
    config, deployment, monitor = system
    assert deployment.stop("buffer", 0) == 0  # a clean stop saves the state on the buffer's side
    saved = json.loads(state_path(config).read_text())
    assert saved["store"]["advantage"]["count"] > 1
    updates = learner_updates(monitor)
    deployment.spawn("buffer", 0)
    assert monitor.wait_for(lambda m: any(b.counters.get("state_restored") == 1.0 for b in m.of("buffer")), WAIT)
    assert monitor.wait_for(lambda m: learner_updates(m) >= updates + 2, WAIT)  # and training goes on


def test_inference_waits_for_a_straggler_only_while_a_recent_actor_is_missing():
    from optima.services.inference.main import Requesters

    seen = Requesters(horizon_s=1.0)
    seen.heard("actor-0", now=10.0)
    assert not seen.missing_from({"actor-0"}, now=10.1)  # one actor: its request is the whole batch
    seen.heard("actor-1", now=10.2)
    assert seen.missing_from({"actor-0"}, now=10.3)  # two: wait (up to max_wait_ms) for the other
    assert not seen.missing_from({"actor-0", "actor-1"}, now=10.3)
    seen.heard("actor-0", now=11.1)
    assert not seen.missing_from({"actor-0"}, now=11.3)  # actor-1 silent for over a second: not awaited
