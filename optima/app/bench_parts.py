"""The training pipeline's kinds of work, each measured alone on one thread: the simulation, the policy's
forward pass at inference, PPO's critic pass in the buffer, and the learner's update. Their CPU-seconds per
sample set the machine's bound (`optima bench pipeline`); `optima bench learner` compares the update in fp32
and bf16.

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

from optima.algos import (algorithm_of, make_critic, make_learner, make_policy, make_store, policy_outputs,
                          record_schema, serving_precision, synthetic_batch)
from optima.algos.common import batch_from_arrays
from optima.algos.schema import SegmentRecorder, step_values
from optima.config import OptimaConfig
from optima.budget import parse_budget
from optima.rl.nets import COMPILE_MIN_BUDGET, act_on_arrays, cpu_has_bf16_units, matmul_precision, resolve_compile
from optima.process import keep_freed_memory
from optima.sim.core import IntersectionVecEnv


def acting_alone(config: OptimaConfig, seconds: float) -> dict[str, float]:
    """CPU-seconds per active agent-step of the simulation and of the forward pass over the active vehicles (in
    the precision an inference replica on the CPU runs), the actor's environments stepping under the policy's
    actions; one thread."""
    torch.set_num_threads(1)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    policy = make_policy(config).eval()
    cpu = torch.device("cpu")
    precision = serving_precision(config, cpu)
    res = env.reset(seed=0)
    for _ in range(20):  # warm-up: kernels compiled or loaded, caches filled
        res = env.step(np.zeros((*res.active.shape, 2)))
    sim = forward = 0.0
    samples = steps = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        t0 = time.thread_time()
        with matmul_precision(precision, cpu):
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
    schema, policy = record_schema(config), make_policy(config).eval()
    store = make_store(config, make_critic(config, policy))
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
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


def bench_learner_for(config: OptimaConfig, tensors, compiled: bool | None = None):
    """The learner the update is timed on, one thread, KL early stopping off (one batch's epochs are what is
    measured); compiled as the learner service would compile it (learner.compile with the run's budget), or as
    `compiled` says. The first update is run here: the warm-up."""
    torch.set_num_threads(1)
    keep_freed_memory()  # as the learner service does
    config = dataclasses.replace(config, ppo=dataclasses.replace(config.ppo, target_kl=0.0))
    learner = make_learner(config, torch.device("cpu"))
    if compiled is None:
        compiled, _ = resolve_compile(config.learner.compile, algorithm_of(config).compiled,
                                      parse_budget(config.run.budget), torch.device("cpu"))
    if compiled:
        learner.compile(tensors)
    learner.update(tensors)
    return learner


def update_alone(config: OptimaConfig, updates: int = 3, batch: tuple[dict, dict] | None = None,
                 learner=None) -> float:
    """CPU-seconds per sample of the algorithm's update (PPO: all configured epochs x minibatches) on one
    learner's batch, one thread, on `learner` or on one bench_learner_for builds."""
    agent, env = batch if batch is not None else simulated_batch(config)
    tensors = batch_from_arrays(agent, env, torch.device("cpu"))
    learner = learner or bench_learner_for(config, tensors)
    start = time.thread_time()
    for _ in range(updates):
        learner.update(tensors)
    return (time.thread_time() - start) / (updates * len(tensors))


def critic_alone(config: OptimaConfig, batch: tuple[dict, dict], passes: int = 3) -> float:
    """CPU-seconds per sample of the buffer's critic pass (PPO) over one learner's batch, one thread and fp32 as
    the buffer runs it; 0 for an algorithm whose buffer values nothing."""
    if not algorithm_of(config).critic:
        return 0.0
    torch.set_num_threads(1)
    policy = make_policy(config).eval()
    rows = batch_from_arrays(*batch, torch.device("cpu")).rows()
    start = time.thread_time()
    with torch.no_grad():
        for _ in range(passes):
            policy.values(rows)
    return (time.thread_time() - start) / (passes * len(rows))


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
        return {**acting_alone(config, seconds), "critic_cpu_s_per_sample": critic_alone(config, batch),
                "update_cpu_s_per_sample": update_alone(config, batch=batch)}
    finally:
        stop.set()
        for process in others:
            process.join(timeout=30)
            if process.is_alive():
                process.terminate()


def bench_learner(config: OptimaConfig, rounds: int = 3, console: Console | None = None,
                  force_bf16: bool = False) -> dict:
    """The update alone in fp32 and in bf16 (learner.precision), each uncompiled and compiled
    (learner.compile), alternating `rounds` times on the same batch so that the machine's other load hits
    every variant alike; medians and their ratios to uncompiled fp32.

    bf16 is left out on a CPU without bf16 matrix units unless `force_bf16`: there torch emulates bf16 products
    (a 2,048 x 256 x 256 product took 213 ms against 3.5 ms in fp32 on an AVX2-only EPYC), and the rounds
    would take many minutes to say only that. The compiled variants are left out under learner.compile off,
    and under auto where a long run would not compile (no C++ compiler); each compiles once, before the
    rounds."""
    console = console or Console(stderr=True)
    skipped = None
    if not (force_bf16 or cpu_has_bf16_units()):
        skipped = "this CPU has no bf16 matrix units (AMX or AVX-512 bf16): bf16 would be emulated; --bf16 runs it"
    compiles, compile_why = resolve_compile(config.learner.compile, algorithm_of(config).compiled,
                                            COMPILE_MIN_BUDGET, torch.device("cpu"))
    batch = simulated_batch(config)
    tensors = batch_from_arrays(*batch, torch.device("cpu"))
    learners = {}
    for precision in ("fp32",) if skipped else ("fp32", "bf16"):
        cfg = dataclasses.replace(config, learner=dataclasses.replace(config.learner, precision=precision))
        for compiled in (False, True) if compiles else (False,):
            learners[precision + (" compiled" if compiled else "")] = (cfg, bench_learner_for(cfg, tensors, compiled))
    rates: dict[str, list[float]] = {name: [] for name in learners}
    for _ in range(rounds):
        for name, (cfg, learner) in learners.items():
            rates[name].append(cfg.learner.instances / update_alone(cfg, batch=batch, learner=learner))
    median = {k: statistics.median(v) for k, v in rates.items()}
    result = {"fp32_samples_per_s": median["fp32"], "bf16_samples_per_s": median.get("bf16"),
              "bf16_speedup": median["bf16"] / median["fp32"] if "bf16" in median else None,
              "bf16_skipped": skipped,
              "compiled_samples_per_s": {k.split()[0]: v for k, v in median.items() if k.endswith("compiled")},
              "compile_speedup": {k.split()[0]: v / median[k.split()[0]] for k, v in median.items()
                                  if k.endswith("compiled")},
              "compile_skipped": None if compiles else compile_why,
              "rounds": {k: [round(r) for r in v] for k, v in rates.items()},
              "config": {"algo": config.algo.name, "policy": config.algo.policy, "hidden": list(config.algo.hidden),
                         "batch_agent_steps": len(next(iter(batch[0].values()))),
                         "env_rows": len(batch[1]["global_state"]), "epochs": config.ppo.epochs,
                         "minibatches": config.ppo.minibatches, "threads": 1}}
    table = Table(title="learner alone: one update of one learner's batch, one thread")
    for column in ("variant", "samples/s (median)", "/ fp32", "rounds"):
        table.add_column(column, justify="right")
    for name, values in rates.items():
        table.add_row(name, f"{median[name]:,.0f}", f"{median[name] / median['fp32']:.2f}x",
                      " ".join(f"{v:,.0f}" for v in values))
    if skipped:
        table.add_row("bf16", "not measured", "", "")
    table.caption = "; ".join(x for x in (skipped, None if compiles else f"not compiled ({compile_why})") if x)
    console.print(table)
    return result
