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
from optima.app.launcher import LocalDeployment, Monitor, free_port
from optima.algos import batch_schema, make_learner, make_policy
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Dims
from optima.rl.nets import act_on_arrays, cpu_has_bf16_units
from optima.runtime import keep_freed_memory
from optima.sim.core import IntersectionVecEnv


def sim_plus_inference(config: OptimaConfig, seconds: float) -> float:
    """Agent-steps/s of the actor's environments with the policy's forward pass, one process, one thread."""
    torch.set_num_threads(1)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    policy = make_policy(config).eval()
    res = env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active)
        steps += int(res.active.sum())
        res = env.step(np.clip(out["action"], -1, 1))
    return steps / (time.perf_counter() - start)


def synthetic_batch(config: OptimaConfig, rows: int, seed: int = 0) -> tuple[dict, dict]:
    """Random arrays of the algorithm's batch schema: `rows` agent-steps, every vehicle of an environment-step
    together (as the buffer serves them), so there are rows / num_vehicles environment rows."""
    rng = np.random.default_rng(seed)
    dims = Dims.of(config.scenario)
    env_rows = max(1, -(-rows // dims.N))
    agent, env = {}, {}
    for f in batch_schema(config):
        count = rows if f.per == "agent" else env_rows
        shape = (count, *dims.resolve(f.shape))
        if f.name.endswith("env_row"):
            a = np.minimum(np.arange(rows) // dims.N + (1 if f.name.startswith("next_") else 0), env_rows - 1)
        elif f.dtype == "bool":
            a = rng.random(shape) < 0.01
        elif f.dtype == "int64":
            a = np.zeros(shape, np.int64)
        else:
            a = rng.normal(size=shape).astype(f.dtype)
        (agent if f.per == "agent" else env)[f.name] = a
    if "action" in agent and config.algo.name != "ppo":
        agent["action"] = np.tanh(agent["action"])
    return agent, env


def learner_alone(config: OptimaConfig, updates: int = 3) -> float:
    """Samples/s of the algorithm's update (PPO: all configured epochs x minibatches) on a synthetic batch of
    one learner's share. KL early stopping is off here: on random data it would cut epochs a real batch needs."""
    torch.set_num_threads(1)
    keep_freed_memory()  # as the learner service does
    config = dataclasses.replace(config, ppo=dataclasses.replace(config.ppo, target_kl=0.0))
    learner = make_learner(config, torch.device("cpu"))
    m = config.batch_agent_steps // config.learner.instances
    batch = batch_from_arrays(*synthetic_batch(config, m), torch.device("cpu"))
    learner.update(batch)  # warm-up
    start = time.perf_counter()
    for _ in range(updates):
        learner.update(batch)
    return updates * m * config.learner.instances / (time.perf_counter() - start)


def bench_learner(config: OptimaConfig, rounds: int = 3, console: Console | None = None,
                  force_bf16: bool = False) -> dict:
    """The update alone in fp32 and in bf16 (learner.precision), alternating `rounds` times on the same
    synthetic batch so that the machine's other load hits both alike; medians and their ratio.

    bf16 is left out on a CPU without bf16 matrix units unless `force_bf16`: there torch emulates bf16 products
    (a 2,048 x 256 x 256 product took 213 ms against 3.5 ms in fp32 on an AVX2-only EPYC), and the rounds
    would take many minutes to say only that."""
    import statistics

    console = console or Console(stderr=True)
    skipped = None
    if not (force_bf16 or cpu_has_bf16_units()):
        skipped = "this CPU has no bf16 matrix units (AMX or AVX-512 bf16): bf16 would be emulated; --bf16 runs it"
    rates: dict[str, list[float]] = {"fp32": []} if skipped else {"fp32": [], "bf16": []}
    for _ in range(rounds):
        for precision in rates:
            cfg = dataclasses.replace(config, learner=dataclasses.replace(config.learner, precision=precision))
            rates[precision].append(learner_alone(cfg))
    median = {k: statistics.median(v) for k, v in rates.items()}
    bf16 = median.get("bf16")
    result = {"fp32_samples_per_s": median["fp32"], "bf16_samples_per_s": bf16,
              "bf16_speedup": None if bf16 is None else bf16 / median["fp32"], "bf16_skipped": skipped,
              "rounds": {k: [round(r) for r in v] for k, v in rates.items()},
              "config": {"algo": config.algo.name, "policy": config.algo.policy, "hidden": list(config.algo.hidden),
                         "batch_agent_steps": config.batch_agent_steps // config.learner.instances,
                         "epochs": config.ppo.epochs, "minibatches": config.ppo.minibatches, "threads": 1}}
    table = Table(title="learner alone: one update of one learner's batch, one thread")
    for column in ("precision", "samples/s (median)", "rounds"):
        table.add_column(column, justify="right")
    for precision, values in rates.items():
        table.add_row(precision, f"{median[precision]:,.0f}", " ".join(f"{v:,.0f}" for v in values))
    if skipped:
        table.add_row("bf16", "not measured", "")
        table.caption = skipped
    else:
        table.add_row("bf16 / fp32", f"{result['bf16_speedup']:.2f}x", "")
    console.print(table)
    return result


def end_to_end(config: OptimaConfig, seconds: float, console: Console) -> dict[str, float]:
    runs = Path(tempfile.mkdtemp(prefix="optima-bench-"))
    config = dataclasses.replace(
        config, transport=dataclasses.replace(config.transport, router=f"tcp/127.0.0.1:{free_port()}"),
        learner=dataclasses.replace(config.learner, dist_port=free_port(), checkpoint_every=10**9),
        run=dataclasses.replace(config.run, name="bench", runs_dir=str(runs)),
        metrics=dataclasses.replace(config.metrics, port=0))
    deployment = LocalDeployment(config, runs / "bench")
    monitor = Monitor(deployment.config)
    try:
        deployment.start_all()
        if not monitor.wait_for(lambda m: m.summary()["updates"] >= 2, 300):
            raise RuntimeError(f"the pipeline did not start training; logs in {runs / 'bench' / 'logs'}")
        first, t0 = monitor.summary(), time.perf_counter()
        windowed = [("buffer", "agent_steps_discarded"), ("buffer", "agent_steps_received"),
                    ("learner", "version_gap_sum"), ("learner", "update_s"), ("learner", "batch_wait_s")]
        at_start = {key: monitor.total(*key) for key in windowed}
        console.print(f"measuring {seconds:.0f} s of training")
        time.sleep(seconds)  # the measurement window
        last, elapsed = monitor.summary(), time.perf_counter() - t0
        grown = lambda service, counter: monitor.total(service, counter) - at_start[(service, counter)]
        received, discarded = grown("buffer", "agent_steps_received"), grown("buffer", "agent_steps_discarded")
        learner_seconds = elapsed * config.learner.instances
        actors = monitor.of("actor")
        served = monitor.total("buffer", "agent_steps_served")
        consumed = last["samples"] - first["samples"]
        return {"batch_bytes_per_agent_step": monitor.total("buffer", "batch_bytes") / served if served else 0.0,
                "segment_bytes_per_agent_step": monitor.total("actor", "segment_bytes") /
                max(monitor.total("actor", "agent_steps"), 1.0),
                "samples_per_s": consumed / elapsed,
                "generated_per_s": (last["generated"] - first["generated"]) / elapsed,
                "updates_per_min": 60 * (last["updates"] - first["updates"]) / elapsed,
                "discarded_fraction": discarded / received if received else 0.0,
                "mean_version_gap": grown("learner", "version_gap_sum") / consumed if consumed else float("nan"),
                # where a learner's wall-clock goes: in its update, and waiting for its next batch
                "learner_update_fraction": grown("learner", "update_s") / learner_seconds,
                "learner_batch_wait_fraction": grown("learner", "batch_wait_s") / learner_seconds,
                "rpc_p50_ms": float(np.mean([a.counters.get("rpc_p50_ms", np.nan) for a in actors])),
                "rpc_p99_ms": float(np.mean([a.counters.get("rpc_p99_ms", np.nan) for a in actors]))}
    finally:
        monitor.close()
        deployment.close()


PAPER_SPLIT = {"actor": {"instances": 2}, "inference": {"replicas": 2}, "learner": {"instances": 2}}
"""The paper's split of services on this box: two of each of actor, inference and learner."""


def paper_split(config: OptimaConfig) -> OptimaConfig:
    return dataclasses.replace(config, **{section: dataclasses.replace(getattr(config, section), **values)
                                          for section, values in PAPER_SPLIT.items()})


def topology(config: OptimaConfig) -> dict:
    return {"actors": config.actor.instances, "envs_per_actor": config.actor.num_envs,
            "inference": config.inference.replicas, "learners": config.learner.instances,
            "segment_horizon": config.actor.segment_horizon, "batch_agent_steps": config.batch_agent_steps,
            "algo": config.algo.name, "policy": config.algo.policy}


def bench_pipeline(config: OptimaConfig, seconds: float = 60.0, split: bool = True,
                   console: Console | None = None) -> dict:
    """End to end in `config` and (split) in the paper's split of it, one after the other, then the parts of
    `config` alone."""
    console = console or Console(stderr=True)
    e2e = end_to_end(config, seconds, console)
    split_e2e = None
    if split:
        split_config = paper_split(config)
        split_e2e = {**end_to_end(split_config, seconds, console), "config": topology(split_config)}
    parts = {"sim_plus_inference_samples_per_s": sim_plus_inference(config, min(seconds, 15.0)),
             "learner_alone_samples_per_s": learner_alone(config)}
    bottleneck = min(parts.values())
    result = {**e2e, **parts, "ratio": e2e["samples_per_s"] / bottleneck,
              "ratio_to_sim_plus_inference": e2e["samples_per_s"] / parts["sim_plus_inference_samples_per_s"],
              "ratio_to_learner_alone": e2e["samples_per_s"] / parts["learner_alone_samples_per_s"],
              "config": {**topology(config), "seconds": seconds}}
    if split_e2e is not None:
        result["paper_split"] = split_e2e
    table = Table(title="training pipeline, one box (local processes)")
    table.add_column("measure")
    table.add_column("configured", justify="right")
    if split_e2e is not None:
        table.add_column("paper split", justify="right")

    def cell(source: dict | None, key: str) -> str:
        if source is None or key not in source:
            return ""
        value = source[key]
        return f"{value:,.3f}" if abs(value) < 10 else f"{value:,.0f}"

    for key in ("samples_per_s", "generated_per_s", "sim_plus_inference_samples_per_s", "learner_alone_samples_per_s",
                "ratio", "updates_per_min", "discarded_fraction", "mean_version_gap", "rpc_p50_ms", "rpc_p99_ms",
                "batch_bytes_per_agent_step", "segment_bytes_per_agent_step"):
        table.add_row(key, cell(result, key), *([cell(split_e2e, key)] if split_e2e is not None else []))
    console.print(table)
    return result
