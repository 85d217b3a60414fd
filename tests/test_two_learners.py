"""Two learner processes train together: gloo group, one share of each batch each, the same versions."""

import json
import math
from dataclasses import astuple
from pathlib import Path

import torch.distributed as dist
import torch.multiprocessing as mp

from optima.algos.schema import Measured
from optima.config import OptimaConfig, from_dict
from optima.app.launcher import LocalDeployment, free_port
from optima.app.monitor import Monitor
from optima.rl.checkpoint import latest_checkpoint, read_meta
from services.learner.main import shared_means


def test_two_learners_share_batches_and_agree_on_versions(tmp_path):
    config = from_dict(OptimaConfig, {
        "scenario": {"num_vehicles": 8, "horizon": 120},
        "transport": {"router": f"tcp/127.0.0.1:{free_port()}", "query_timeout_s": 5.0, "status_interval_s": 0.2},
        "actor": {"instances": 1, "num_envs": 2, "segment_horizon": 16},
        "buffer": {"batch_sequences": 16},
        "learner": {"instances": 2, "dist_port": free_port(), "compile": "off"},
        "algo": {"hidden": [32, 32]}, "ppo": {"epochs": 1, "minibatches": 2},
        "run": {"name": "two", "runs_dir": str(tmp_path)}, "metrics": {"port": 0},
    })
    deployment = LocalDeployment(config, Path(config.run.runs_dir) / config.run.name)
    monitor = Monitor(deployment.config)
    try:
        deployment.start_all()
        ranks = lambda m: m.of("learner")
        assert monitor.wait_for(lambda m: len(ranks(m)) == 2 and min(s.counters["updates"] for s in ranks(m)) >= 3,
                                120), deployment.failed()
        # Each rank's update consumed its own share, served before it; the buffer's status may be older than
        # the learners', so a later one is awaited rather than comparing two snapshots taken apart.
        updates = sum(s.counters["updates"] for s in ranks(monitor))
        served = lambda m: m.of("buffer")[0].counters["batches_served"] if m.of("buffer") else 0
        assert monitor.wait_for(lambda m: served(m) >= updates, 30), (served(monitor), updates)
        for s in ranks(monitor):  # every share is half the batch
            assert s.counters["samples"] <= s.counters["updates"] * 8 * 16
        assert deployment.stop("learner", 1) == 0
        assert deployment.processes["learner", 0].popen.wait(timeout=60) == 0  # a SIGTERM to one rank ends both
        meta = read_meta(latest_checkpoint(deployment.run_dir / "checkpoints"))
        final = [s for s in ranks(monitor) if s.state == "stopping"]
        assert len(final) == 2 and len({s.policy_version for s in final}) == 1  # the ranks stepped in lockstep
        assert meta["version"] == final[0].policy_version
        a, b = (s.counters["weights_checksum"] for s in final)
        assert abs(a - b) <= 1e-9 * abs(a)  # and hold the same weights
    finally:
        monitor.close()
        deployment.close()



def _share(rank: int, port: int, measures: list, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=2)
    try:
        shared = astuple(shared_means(Measured(*measures[rank]), 2))
        Path(out, f"{rank}.json").write_text(json.dumps([repr(v) for v in shared]))
    finally:
        dist.destroy_process_group()


def test_the_ranks_share_each_measure_over_those_that_have_one(tmp_path):
    """The multipliers' inputs in one all-reduce: each measure's mean over the ranks with a value, NaN if none
    (cost, success, travel: both ranks, neither, one)."""
    nan = math.nan
    measures = [[1.0, nan, nan], [3.0, nan, 0.5]]
    mp.spawn(_share, args=(free_port(), measures, str(tmp_path)), nprocs=2)
    for rank in (0, 1):
        got = [float(v) for v in json.loads((tmp_path / f"{rank}.json").read_text())]
        assert got[0] == 2.0 and math.isnan(got[1]) and got[2] == 0.5, (rank, got)
