"""The training pipeline's three kinds of work, each measured alone on one thread: the simulation, the policy's
forward pass at inference, and the learner's update. Their CPU-seconds per sample set the machine's bound
(`optima bench pipeline`); `optima bench learner` compares the update in fp32 and bf16.

The sample mix is the pipeline's own: the configured actor's environments under a freshly initialized policy
(as a run starts), the forward over their active vehicles only (what inference computes), and the update on a
batch the configured buffer assembled from such a rollout (its environment rows and active agents as
training has them, not a synthetic stand-in).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import statistics
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from optima.algos import algorithm_of, batch_schema, make_learner, make_policy, make_store, policy_outputs, record_schema
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Dims, SegmentRecorder, step_values
from optima.config import OptimaConfig
from optima.rl.nets import act_on_arrays, cpu_has_bf16_units
from optima.process import keep_freed_memory
from optima.sim.core import IntersectionVecEnv


def acting_alone(config: OptimaConfig, seconds: float) -> dict[str, float]:
    """CPU-seconds per active agent-step of the simulation and of the forward pass over the active vehicles,
    the actor's environments stepping under the policy's actions; one thread."""
    torch.set_num_threads(1)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    policy = make_policy(config).eval()
    res = env.reset(seed=0)
    for _ in range(20):  # warm-up: kernels compiled or loaded, caches filled
        res = env.step(np.zeros((*res.active.shape, 2)))
    sim = forward = 0.0
    samples = steps = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        t0 = time.thread_time()
        action = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active)["action"]
        t1 = time.thread_time()
        samples, steps = samples + int(res.active.sum()), steps + 1
        res = env.step(np.clip(action, -1, 1))
        sim, forward = sim + time.thread_time() - t1, forward + t1 - t0
    return {"sim_cpu_s_per_sample": sim / samples, "forward_cpu_s_per_sample": forward / samples,
            "active_fraction": samples / (steps * res.active.size)}


def simulated_batch(config: OptimaConfig, seed: int = 0) -> tuple[dict, dict]:
    """One learner's batch as the configured buffer assembles it from segments of the actor's environments
    under a fresh policy's actions (stochastic, as in training)."""
    torch.manual_seed(seed)
    schema, store = record_schema(config), make_store(config)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    policy = make_policy(config).eval()
    res = env.reset(seed=seed)
    act = lambda r: act_on_arrays(policy, r.observation, r.neighbours, r.global_state, r.active)
    for _ in range(10_000):
        recorder, outputs = SegmentRecorder(schema), act(res)
        for _ in range(config.actor.segment_horizon):
            after = env.step(np.clip(outputs["action"], -1, 1))
            recorder.record(step_values(res, outputs, 0, after))
            res, outputs = after, act(after)
        tail = {name: outputs[name] for name in policy_outputs(config)}
        for e, steps, tail_e in recorder.segments(step_values(res, tail, 0)):
            store.add(("bench", e), {f.name: steps[f.name] for f in schema.of("agent")},
                      {f.name: steps[f.name] for f in schema.of("env")}, tail_e)
        taken = store.take_batch()
        if taken is not None:
            return taken[0], taken[1]  # what the buffer sends the learner
    raise RuntimeError("the buffer assembled no batch from 10,000 segments")


def update_alone(config: OptimaConfig, updates: int = 3, batch: tuple[dict, dict] | None = None) -> float:
    """CPU-seconds per sample of the algorithm's update (PPO: all configured epochs x minibatches) on one
    learner's batch, one thread. KL early stopping is off here: one batch's epochs are what is measured."""
    torch.set_num_threads(1)
    keep_freed_memory()  # as the learner service does
    config = dataclasses.replace(config, ppo=dataclasses.replace(config.ppo, target_kl=0.0))
    learner = make_learner(config, torch.device("cpu"))
    agent, env = batch if batch is not None else simulated_batch(config)
    tensors = batch_from_arrays(agent, env, torch.device("cpu"))
    learner.update(tensors)  # warm-up
    start = time.thread_time()
    for _ in range(updates):
        learner.update(tensors)
    return (time.thread_time() - start) / (updates * len(tensors))


def learner_alone(config: OptimaConfig, updates: int = 3, batch: tuple[dict, dict] | None = None) -> float:
    """Samples/s of the update alone, every learner rank at this rate."""
    return config.learner.instances / update_alone(config, updates, batch)


def _keep_busy(config: OptimaConfig, stop) -> None:
    """A process that runs the learner's update until told to stop: the load a busy core puts on its
    neighbours (shared caches, memory bandwidth, and on SMT hosts the same physical core)."""
    torch.set_num_threads(1)
    learner = make_learner(config, torch.device("cpu"))
    tensors = batch_from_arrays(*synthetic_batch(config, config.batch_agent_steps // config.learner.instances),
                                torch.device("cpu"))
    while not stop.is_set():
        learner.update(tensors)


def parts_under_load(config: OptimaConfig, seconds: float, batch: tuple[dict, dict]) -> dict[str, float]:
    """The parts' CPU-seconds per sample measured while every other core runs the update: what each part costs
    when the machine is as busy as training keeps it (on these VMs 1.2-2x its cost alone)."""
    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    others = [context.Process(target=_keep_busy, args=(config, stop), daemon=True)
              for _ in range(len(os.sched_getaffinity(0)) - 1)]
    for process in others:
        process.start()
    try:
        time.sleep(3.0)  # the others built their learner and are updating
        return {**acting_alone(config, seconds), "update_cpu_s_per_sample": update_alone(config, batch=batch)}
    finally:
        stop.set()
        for process in others:
            process.join(timeout=30)
            if process.is_alive():
                process.terminate()


def bench_learner(config: OptimaConfig, rounds: int = 3, console: Console | None = None,
                  force_bf16: bool = False) -> dict:
    """The update alone in fp32 and in bf16 (learner.precision), alternating `rounds` times on the same
    batch so that the machine's other load hits both alike; medians and their ratio.

    bf16 is left out on a CPU without bf16 matrix units unless `force_bf16`: there torch emulates bf16 products
    (a 2,048 x 256 x 256 product took 213 ms against 3.5 ms in fp32 on an AVX2-only EPYC), and the rounds
    would take many minutes to say only that."""
    console = console or Console(stderr=True)
    skipped = None
    if not (force_bf16 or cpu_has_bf16_units()):
        skipped = "this CPU has no bf16 matrix units (AMX or AVX-512 bf16): bf16 would be emulated; --bf16 runs it"
    rates: dict[str, list[float]] = {"fp32": []} if skipped else {"fp32": [], "bf16": []}
    batch = simulated_batch(config)
    for _ in range(rounds):
        for precision in rates:
            cfg = dataclasses.replace(config, learner=dataclasses.replace(config.learner, precision=precision))
            rates[precision].append(learner_alone(cfg, batch=batch))
    median = {k: statistics.median(v) for k, v in rates.items()}
    bf16 = median.get("bf16")
    result = {"fp32_samples_per_s": median["fp32"], "bf16_samples_per_s": bf16,
              "bf16_speedup": None if bf16 is None else bf16 / median["fp32"], "bf16_skipped": skipped,
              "rounds": {k: [round(r) for r in v] for k, v in rates.items()},
              "config": {"algo": config.algo.name, "policy": config.algo.policy, "hidden": list(config.algo.hidden),
                         "batch_agent_steps": len(next(iter(batch[0].values()))),
                         "env_rows": len(batch[1]["global_state"]), "epochs": config.ppo.epochs,
                         "minibatches": config.ppo.minibatches, "threads": 1}}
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


def synthetic_batch(config: OptimaConfig, rows: int, seed: int = 0) -> tuple[dict, dict]:
    """Random arrays of the algorithm's batch schema: `rows` agent-steps, every vehicle of an environment-step
    together, so there are rows / num_vehicles environment rows (for tests of every field's path)."""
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
    if "action" in agent and algorithm_of(config).squashed_actions:
        agent["action"] = np.tanh(agent["action"])
    return agent, env
