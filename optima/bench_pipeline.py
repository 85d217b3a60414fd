"""`optima bench pipeline`: end-to-end training throughput of the one-box deployment, against its parts
measured in the same run (simulator + inference in one process, the learner alone on a synthetic batch)."""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from optima.config import OptimaConfig
from optima.launcher import LocalDeployment, Monitor, free_port
from optima.rl.model import ActorCritic, act_on_arrays
from optima.rl.ppo import Batch, ppo_update
from optima.sim.core import IntersectionVecEnv
from optima.weights import spec_for


def sim_plus_inference(config: OptimaConfig, seconds: float) -> float:
    """Agent-steps/s of the actor's environments with the policy's forward pass, one process, one thread."""
    torch.set_num_threads(1)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    model = ActorCritic(spec_for(config)).eval()
    res = env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        action, _, _ = act_on_arrays(model, res.observation, res.neighbours, res.global_state)
        steps += int(res.active.sum())
        res = env.step(np.clip(action, -1, 1))
    return steps / (time.perf_counter() - start)


def learner_alone(config: OptimaConfig, updates: int = 3) -> float:
    """Samples/s of PPO updates (all configured epochs x minibatches) on a synthetic batch of the batch size.

    KL early stopping is off here: on random data it would cut epochs that a real batch may need.
    """
    torch.set_num_threads(1)
    config = dataclasses.replace(config, learner=dataclasses.replace(config.learner, target_kl=0.0))
    spec = spec_for(config)
    model = ActorCritic(spec)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learner.lr)
    m = config.batch_agent_steps // config.learner.instances
    g = torch.Generator().manual_seed(0)
    k, f = config.scenario.neighbours, spec.neighbour_size // config.scenario.neighbours
    batch = Batch(observation=torch.randn(m, spec.observation_size, generator=g),
                  neighbours=torch.randn(m, k, f, generator=g), global_state=torch.randn(m, spec.global_size, generator=g),
                  action=torch.randn(m, 2, generator=g), log_prob=torch.randn(m, generator=g) - 2,
                  value=torch.randn(m, generator=g), advantage=torch.randn(m, generator=g),
                  returns=torch.randn(m, generator=g))
    ppo_update(model, optimizer, batch, config.learner, g)  # warm-up
    start = time.perf_counter()
    for _ in range(updates):
        ppo_update(model, optimizer, batch, config.learner, g)
    return updates * m * config.learner.instances / (time.perf_counter() - start)


def end_to_end(config: OptimaConfig, seconds: float, console: Console) -> dict[str, float]:
    runs = Path(tempfile.mkdtemp(prefix="optima-bench-"))
    config = dataclasses.replace(
        config, transport=dataclasses.replace(config.transport, router=f"tcp/127.0.0.1:{free_port()}"),
        learner=dataclasses.replace(config.learner, dist_port=free_port(), checkpoint_every=10**9),
        run=dataclasses.replace(config.run, name="bench", runs_dir=str(runs), metrics_port_base=0))
    deployment = LocalDeployment(config, runs / "bench")
    monitor = Monitor(config)
    try:
        deployment.start_all()
        if not monitor.wait_for(lambda m: m.summary()["updates"] >= 2, 300):
            raise RuntimeError(f"the pipeline did not start training; logs in {runs / 'bench' / 'logs'}")
        first, t0 = monitor.summary(), time.perf_counter()
        discarded0 = (monitor.total("buffer", "agent_steps_discarded"), monitor.total("buffer", "agent_steps_received"))
        console.print(f"measuring {seconds:.0f} s of training")
        time.sleep(seconds)  # the measurement window
        last, elapsed = monitor.summary(), time.perf_counter() - t0
        received = monitor.total("buffer", "agent_steps_received") - discarded0[1]
        discarded = monitor.total("buffer", "agent_steps_discarded") - discarded0[0]
        actors = monitor.of("actor")
        return {"samples_per_s": (last["samples"] - first["samples"]) / elapsed,
                "generated_per_s": (last["generated"] - first["generated"]) / elapsed,
                "updates_per_min": 60 * (last["updates"] - first["updates"]) / elapsed,
                "discarded_fraction": discarded / received if received else 0.0,
                "rpc_p50_ms": float(np.mean([a.counters.get("rpc_p50_ms", np.nan) for a in actors])),
                "rpc_p99_ms": float(np.mean([a.counters.get("rpc_p99_ms", np.nan) for a in actors]))}
    finally:
        monitor.close()
        deployment.close()


def bench_pipeline(config: OptimaConfig, seconds: float = 60.0, console: Console | None = None) -> dict:
    console = console or Console(stderr=True)
    e2e = end_to_end(config, seconds, console)
    parts = {"sim_plus_inference_samples_per_s": sim_plus_inference(config, min(seconds, 15.0)),
             "learner_alone_samples_per_s": learner_alone(config)}
    bottleneck = min(parts.values())
    result = {**e2e, **parts, "ratio": e2e["samples_per_s"] / bottleneck,
              "ratio_to_sim_plus_inference": e2e["samples_per_s"] / parts["sim_plus_inference_samples_per_s"],
              "ratio_to_learner_alone": e2e["samples_per_s"] / parts["learner_alone_samples_per_s"],
              "config": {"actors": config.actor.instances, "envs_per_actor": config.actor.num_envs,
                         "inference": config.inference.replicas, "learners": config.learner.instances,
                         "batch_agent_steps": config.batch_agent_steps, "epochs": config.learner.epochs,
                         "minibatches": config.learner.minibatches, "seconds": seconds}}
    table = Table(title="training pipeline, one box (local processes)")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for key in ("samples_per_s", "generated_per_s", "sim_plus_inference_samples_per_s", "learner_alone_samples_per_s",
                "ratio", "updates_per_min", "discarded_fraction", "rpc_p50_ms", "rpc_p99_ms"):
        table.add_row(key, f"{result[key]:,.3f}" if abs(result[key]) < 10 else f"{result[key]:,.0f}")
    console.print(table)
    return result
