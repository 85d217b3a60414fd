"""Benchmarks: every number comes from a run in this process, against a baseline run in the same process."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from optima.config import ScenarioConfig
from optima.sim.core import IntersectionVecEnv
from optima.sim.scripted import random_policy, route_follower


@dataclass(frozen=True)
class SimRun:
    backend: str
    num_envs: int
    steps: int
    agent_steps: int
    seconds: float

    @property
    def agent_steps_per_s(self) -> float:
        return self.agent_steps / self.seconds


WORKLOADS = ("random", "route_follower")
"""random: uniform random actions (the headline); route_follower: the scripted lane follower, traffic that
drives its routes and queues as a trained policy does (rigid contacts cost what they cost in such traffic)."""


def time_sim(backend: str, num_envs: int, seconds: float, config: ScenarioConfig, seed: int = 0,
             max_steps: int = 100_000, on_step=None, workload: str = "random") -> SimRun:
    """`workload` actions for about `seconds` of simulator time (after one warm-up step; choosing the actions is
    not counted); counts agent-steps of acting agents."""
    env = IntersectionVecEnv(config, num_envs=num_envs, backend=backend)
    result = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    if workload == "random":
        def act(_):
            return random_policy(env, rng)
    elif workload == "route_follower":
        def act(result):
            return route_follower(env, result)
    else:
        raise ValueError(f"unknown workload {workload!r} (expected one of {WORKLOADS})")
    result = env.step(act(result))
    agent_steps = steps = 0
    seconds_in_sim = 0.0
    while steps < max_steps and seconds_in_sim < seconds:
        agent_steps += int(env.state.alive.sum())
        actions = act(result)
        start = time.perf_counter()
        result = env.step(actions)
        seconds_in_sim += time.perf_counter() - start
        steps += 1
        if on_step is not None:
            on_step()
    return SimRun(backend, num_envs, steps, agent_steps, seconds_in_sim)


def bench_sim(seconds: float = 5.0, reference_seconds: float = 10.0, env_counts: tuple[int, ...] = (1, 64),
              console: Console | None = None) -> dict:
    console = console or Console(stderr=True)
    config = ScenarioConfig()
    plan = [("optima", e, seconds, config, "random") for e in env_counts]
    plan.append(("highway", 1, reference_seconds, config, "random"))
    # the two contact modes in each workload, in the same run (the default's own random run is the headline's)
    contact_plan = [("optima", max(env_counts), seconds, config.replace(crash_mode=mode), workload)
                    for workload in WORKLOADS for mode in ("rigid", "continue")
                    if (workload, mode) != ("random", config.crash_mode)]
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as progress:
        def timed(backend, envs, budget, cfg, workload):
            task = progress.add_task(f"{backend} E={envs} {cfg.crash_mode} {workload}", total=None)
            run = time_sim(backend, envs, budget, cfg, workload=workload, on_step=lambda: progress.advance(task))
            progress.remove_task(task)
            return run

        runs = [timed(*entry) for entry in plan]
        contact_runs = {(entry[4], entry[3].crash_mode): timed(*entry) for entry in contact_plan}
    contact_runs["random", config.crash_mode] = runs[env_counts.index(max(env_counts))]
    ours = [r for r in runs if r.backend == "optima"]
    best = max(ours, key=lambda r: r.agent_steps_per_s)
    reference = runs[-1]
    table = Table(title=f"intersection-40 simulator, {config.num_vehicles} vehicles, {config.crash_mode} "
                        "contacts, random actions, 1 thread")
    for col in ("backend", "envs", "steps", "agent-steps/s", "speedup"):
        table.add_column(col, justify="right")
    for r in runs:
        table.add_row(r.backend, str(r.num_envs), str(r.steps), f"{r.agent_steps_per_s:,.0f}",
                      f"{r.agent_steps_per_s / reference.agent_steps_per_s:,.0f}x")
    console.print(table)
    by_workload = {}
    for workload in WORKLOADS:
        rate = {mode: contact_runs[workload, mode].agent_steps_per_s for mode in ("rigid", "continue")}
        by_workload[workload] = {"agent_steps_per_s": rate, "rigid_over_continue": rate["rigid"] / rate["continue"]}
        console.print(f"E={max(env_counts)} {workload}: rigid {rate['rigid']:,.0f} agent-steps/s, continue "
                      f"(pass through) {rate['continue']:,.0f} ({rate['rigid'] / rate['continue']:.2f}x)")
    return {
        "agents": config.num_vehicles,
        "crash_mode": config.crash_mode,
        "optima": {"agent_steps_per_s": best.agent_steps_per_s, "num_envs": best.num_envs, "threads": 1,
                   "by_num_envs": {str(r.num_envs): r.agent_steps_per_s for r in ours}},
        "highway_env": {"agent_steps_per_s": reference.agent_steps_per_s, "num_envs": 1, "road": "Road"},
        "speedup": best.agent_steps_per_s / reference.agent_steps_per_s,
        "crash_modes": {"num_envs": max(env_counts), "by_workload": by_workload},
    }
