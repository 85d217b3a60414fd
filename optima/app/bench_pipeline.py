"""`optima bench pipeline`: end-to-end training throughput of the one-box deployment and where its core-seconds
go, against the machine's bound measured in the same run.

Every process's CPU-seconds over the measured window come from /proc (actor, inference, buffer, learner, and
this process, which runs the router and the monitor), and the phases of each service's loop from the
services' own clocks (runtime.PhaseClock). The bound is cores / (CPU-seconds per sample of the simulation +
the inference forward + PPO's critic pass in the buffer + the learner update), each measured alone on one
thread (optima/app/bench_parts.py): what the machine could train if it did nothing else. The loaded bound
measures the same parts while every other core runs the update, as training keeps them: on shared or SMT
cores a part costs more then, and that is the machine, not the pipeline. Whatever is not those parts at their
loaded cost is overhead (serialization, the router hop, the buffer, Python glue), a fraction of the
CPU-seconds spent; idle cores are reported apart.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from optima.app.bench_parts import acting_alone, critic_alone, parts_under_load, simulated_batch, update_alone
from optima.app.launcher import LocalDeployment, free_port
from optima.app.monitor import Monitor
from optima.config import OptimaConfig

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU-seconds of one process so far, all its threads (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def process_cpu(deployment: LocalDeployment) -> dict[str, float]:
    """CPU-seconds so far of each service process and of this one (router and monitor)."""
    used = {proc.name: cpu_seconds(proc.popen.pid) for proc in deployment.processes.values()}
    used["router+monitor"] = cpu_seconds(os.getpid())
    return used


def phases(monitor: Monitor) -> list[tuple[str, str]]:
    """(service, counter) of every loop phase the services clock (runtime.PhaseClock: cpu_s_<phase>)."""
    return sorted({(service, name) for service in ("actor", "inference", "buffer", "learner")
                   for status in monitor.of(service) for name in status.counters if name.startswith("cpu_s_")})


def usable_cores() -> int:
    return len(os.sched_getaffinity(0))


def end_to_end(config: OptimaConfig, seconds: float, console: Console) -> dict:
    runs = Path(tempfile.mkdtemp(prefix="optima-bench-"))
    config = dataclasses.replace(
        config, transport=dataclasses.replace(config.transport, router=f"tcp/127.0.0.1:{free_port()}"),
        learner=dataclasses.replace(config.learner, dist_port=free_port(), checkpoint_every=10**9),
        run=dataclasses.replace(config.run, name="bench", runs_dir=str(runs)),
        metrics=dataclasses.replace(config.metrics, port=0))
    cores = usable_cores()  # before the deployment: run.cores=learner_apart pins this process to the others
    deployment = LocalDeployment(config, runs / "bench")
    monitor = Monitor(deployment.config)
    try:
        deployment.start_all()
        if not monitor.wait_for(lambda m: m.summary()["updates"] >= 2, 300):
            raise RuntimeError(f"the pipeline did not start training; logs in {runs / 'bench' / 'logs'}")
        first, t0, cpu_at_start = monitor.summary(), time.perf_counter(), process_cpu(deployment)
        windowed = [("buffer", "agent_steps_discarded"), ("buffer", "agent_steps_received"),
                    ("learner", "version_gap_sum"), ("learner", "update_s"), ("learner", "batch_wait_s")]
        clocked = phases(monitor)  # those reported now: a window's growth needs its start
        windowed += clocked
        at_start = {key: monitor.total(*key) for key in windowed}
        console.print(f"measuring {seconds:.0f} s of training")
        time.sleep(seconds)  # the measurement window
        last, elapsed, cpu_at_end = monitor.summary(), time.perf_counter() - t0, process_cpu(deployment)
        grown = lambda service, counter: monitor.total(service, counter) - at_start[(service, counter)]
        received, discarded = grown("buffer", "agent_steps_received"), grown("buffer", "agent_steps_discarded")
        learner_seconds = elapsed * config.learner.instances
        actors = monitor.of("actor")
        served = monitor.total("buffer", "agent_steps_served")
        consumed = last["samples"] - first["samples"]
        spent = {name: cpu_at_end[name] - cpu_at_start.get(name, 0.0) for name in cpu_at_end}
        return {"cpu_s_per_1k_samples": {name: 1000 * s / max(consumed, 1) for name, s in spent.items()},
                "phase_cpu_s_per_1k_samples": {f"{service}.{counter[6:]}": 1000 * grown(service, counter) /
                                               max(consumed, 1) for service, counter in clocked},
                "cpu_s_spent": sum(spent.values()), "cores": cores, "seconds": elapsed, "consumed": consumed,
                "idle_fraction": max(0.0, 1 - sum(spent.values()) / (cores * elapsed)),
                "batch_bytes_per_agent_step": monitor.total("buffer", "batch_bytes") / served if served else 0.0,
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


def work_per_sample(parts: dict) -> float:
    return (parts["sim_cpu_s_per_sample"] + parts["forward_cpu_s_per_sample"] + parts["critic_cpu_s_per_sample"]
            + parts["update_cpu_s_per_sample"])


def accounting(e2e: dict, parts: dict, loaded: dict) -> dict:
    """The end-to-end run's core-seconds against the parts: the bound (parts alone on an idle machine) and the
    loaded bound (parts while the other cores are busy), overhead as a fraction of the CPU-seconds spent (what
    is not the parts' work at their loaded cost), and idle cores apart."""
    bound, loaded_bound = e2e["cores"] / work_per_sample(parts), e2e["cores"] / work_per_sample(loaded)
    useful = work_per_sample(loaded) * e2e["consumed"]
    return {"bound_samples_per_s": bound, "ratio_to_bound": e2e["samples_per_s"] / bound,
            "loaded_bound_samples_per_s": loaded_bound, "ratio_to_loaded_bound": e2e["samples_per_s"] / loaded_bound,
            "overhead_fraction": max(0.0, 1 - useful / e2e["cpu_s_spent"]) if e2e["cpu_s_spent"] else float("nan")}


def bench_pipeline(config: OptimaConfig, seconds: float = 60.0, split: bool = True,
                   console: Console | None = None) -> dict:
    """End to end in `config` and (split) in the paper's split of it, one after the other, then the parts of
    `config` alone, and the accounting of each deployment against them."""
    console = console or Console(stderr=True)
    e2e = end_to_end(config, seconds, console)
    split_e2e = None
    if split:
        split_config = paper_split(config)
        split_e2e = {**end_to_end(split_config, seconds, console), "config": topology(split_config)}
    batch = simulated_batch(config)
    parts = {**acting_alone(config, min(seconds, 15.0)), "critic_cpu_s_per_sample": critic_alone(config, batch),
             "update_cpu_s_per_sample": update_alone(config, batch=batch)}
    loaded = parts_under_load(config, min(seconds, 15.0), batch)
    parts["sim_plus_inference_samples_per_s"] = 1 / (parts["sim_cpu_s_per_sample"] + parts["forward_cpu_s_per_sample"])
    parts["learner_alone_samples_per_s"] = config.learner.instances / parts["update_cpu_s_per_sample"]
    bottleneck = min(parts["sim_plus_inference_samples_per_s"], parts["learner_alone_samples_per_s"])
    result = {**e2e, **parts, **accounting(e2e, parts, loaded), "ratio": e2e["samples_per_s"] / bottleneck,
              "loaded": loaded,
              "ratio_to_sim_plus_inference": e2e["samples_per_s"] / parts["sim_plus_inference_samples_per_s"],
              "ratio_to_learner_alone": e2e["samples_per_s"] / parts["learner_alone_samples_per_s"],
              "config": {**topology(config), "seconds": seconds}}
    if split_e2e is not None:  # the same work per sample: the split only places it differently
        result["paper_split"] = {**split_e2e, **accounting(split_e2e, parts, loaded)}
    console.print(pipeline_table(result, result.get("paper_split")))
    return result


ROWS = ("samples_per_s", "bound_samples_per_s", "ratio_to_bound", "loaded_bound_samples_per_s",
        "ratio_to_loaded_bound", "overhead_fraction", "idle_fraction",
        "generated_per_s", "sim_plus_inference_samples_per_s", "learner_alone_samples_per_s", "updates_per_min",
        "discarded_fraction", "mean_version_gap", "rpc_p50_ms", "rpc_p99_ms", "batch_bytes_per_agent_step",
        "segment_bytes_per_agent_step")


def pipeline_table(result: dict, split: dict | None) -> Table:
    table = Table(title=f"training pipeline, one box (local processes, {result['cores']} cores)")
    table.add_column("measure")
    table.add_column("configured", justify="right")
    if split is not None:
        table.add_column("paper split", justify="right")

    def cell(source: dict | None, key: str) -> str:
        if source is None or key not in source:
            return ""
        value = source[key]
        return f"{value:,.3f}" if abs(value) < 10 else f"{value:,.0f}"

    for key in ROWS:
        table.add_row(key, cell(result, key), *([cell(split, key)] if split is not None else []))
    for name in sorted(set(result["cpu_s_per_1k_samples"]) | set((split or {}).get("cpu_s_per_1k_samples", {}))):
        table.add_row(f"cpu-s / 1k samples: {name}", cell(result["cpu_s_per_1k_samples"], name),
                      *([cell(split["cpu_s_per_1k_samples"], name)] if split is not None else []))
    for name in sorted(result["phase_cpu_s_per_1k_samples"]):
        table.add_row(f"  of which {name}", cell(result["phase_cpu_s_per_1k_samples"], name),
                      *([cell(split["phase_cpu_s_per_1k_samples"], name)] if split is not None else []))
    for part in ("sim", "forward", "update"):
        alone, loaded = result[f"{part}_cpu_s_per_sample"], result["loaded"][f"{part}_cpu_s_per_sample"]
        table.add_row(f"cpu-s / 1k samples {part}: alone, loaded", f"{1000 * alone:.3f}, {1000 * loaded:.3f}",
                      *([""] if split is not None else []))
    return table
