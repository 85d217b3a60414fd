"""Every algorithm x policy trains over the real services (processes, Zenoh on loopback) on a small scenario:
updates happen, losses stay finite and a quantity that must move does. PPO: every update moves the policy
(approximate KL > 0; that it moves the right way is tests/test_learning.py's deterministic check, since the
explained variance over a few updates proved too noisy to test here); SAC: the temperature falls towards its
entropy target; DDPG, TD3 and any algorithm without a
declared direction: every update moves the networks (their weights checksum changes from report to report;
the direction of the deterministic policy gradient is tests/test_algorithms.py's exact check, since the mean of
Q(s, mu(s)) - Q(s, a) over six reports proved too noisy here: it came out at -0.0002 in one clean-clone CI run)."""

import math
from pathlib import Path

import pytest

from optima.algos import ALGORITHMS, REGISTERED
from optima.config import OptimaConfig, from_dict
from optima.app.launcher import LocalDeployment, free_port
from optima.app.monitor import Monitor
from optima.rl.checkpoint import latest_checkpoint, read_meta

# the reported quantity, and what it must do between the first three reports and the last three; an algorithm
# not named here (DDPG, TD3, any newly registered one) must move its networks with every reported update
DIRECTION = {"ppo": ("loss_approx_kl", lambda first, last: first > 0 and last > 0),
             "sac": ("loss_alpha", lambda first, last: last < first)}
EVERY_UPDATE_MOVES = ("weights_checksum", None)
UPDATES = 16


def config(tmp_path, algo: str, policy: str) -> OptimaConfig:
    off_policy = {"batch_size": 128, "updates_per_batch": 2, "replay_ratio": 2.0}
    return from_dict(OptimaConfig, {
        "scenario": {"num_vehicles": 8, "horizon": 120},
        "transport": {"router": f"tcp/127.0.0.1:{free_port()}", "query_timeout_s": 5.0, "status_interval_s": 0.2},
        # CTCE with two actors and two replicas: batching must keep every actor's environments whole
        "actor": {"instances": 2 if policy == "ctce" else 1, "num_envs": 2, "segment_horizon": 16},
        "inference": {"replicas": 2 if policy == "ctce" else 1, "max_batch": 4},
        "buffer": {"batch_sequences": 16, "replay_min": 512},
        "learner": {"instances": 1, "dist_port": free_port(), "checkpoint_every": 5, "compile": "off"},
        "algo": {"name": algo, "policy": policy, "hidden": [32, 32]},
        "ppo": {"epochs": 4, "minibatches": 2, "lr": 1e-3, "vf_coef": 1.0},
        **{name: off_policy for name, a in ALGORITHMS.items() if not a.on_policy},
        "run": {"name": f"{algo}-{policy}", "runs_dir": str(tmp_path)}, "metrics": {"port": 0},
    })


@pytest.mark.parametrize("algo", REGISTERED)
@pytest.mark.parametrize("policy", ["ctde", "ctce"])
def test_algorithm_trains_over_the_services(tmp_path, algo, policy):
    cfg = config(tmp_path, algo, policy)
    deployment = LocalDeployment(cfg, Path(cfg.run.runs_dir) / cfg.run.name)
    monitor = Monitor(deployment.config)
    key, moved = DIRECTION.get(algo, EVERY_UPDATE_MOVES)
    seen: dict[float, float] = {}

    def record(m: Monitor) -> bool:
        for s in m.of("learner"):
            if key in s.counters:
                seen.setdefault(s.counters["updates"], s.counters[key])
        return len(seen) >= 6 and max(seen) >= UPDATES  # six distinct reports: first and last three

    try:
        deployment.start_all()
        assert monitor.wait_for(record, 240), (deployment.failed(), seen)
        learner = monitor.of("learner")[0].counters
        losses = {k: v for k, v in learner.items() if k.startswith("loss_")}
        assert losses and all(math.isfinite(v) for v in losses.values()), losses
        values = [seen[u] for u in sorted(seen)]
        first, last = sum(values[:3]) / 3, sum(values[-3:]) / 3
        if moved is None:  # each reported update changed the networks
            assert len(set(values)) == len(values), (key, values)
        else:
            assert moved(first, last), (key, values)
        actors = monitor.of("actor")
        assert actors and max(a.counters["policy_version"] for a in actors) >= 2  # actors act with new versions
        assert monitor.total("buffer", "rejected_messages") == 0
    finally:
        monitor.close()
        deployment.close()
    meta = read_meta(latest_checkpoint(deployment.run_dir / "checkpoints"))
    assert meta["algo"] == algo and meta["policy"] == policy
