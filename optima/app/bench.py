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


def time_sims(entries: list[tuple[str, int, ScenarioConfig, str]], seconds: float, seed: int = 0,
              max_steps: int = 100_000, on_step=None) -> list[SimRun]:
    """Runs (backend, num_envs, config, workload) in lockstep, alternating which steps first, until together
    they have had about `seconds` of simulator time each (after one warm-up step; choosing the actions is not
    counted); counts agent-steps of acting agents. Side by side, a slower or faster spell of a shared machine
    falls on all of them alike, so their ratios hold where back-to-back runs drift."""
    runs = []
    for backend, num_envs, config, workload in entries:
        if workload not in WORKLOADS:
            raise ValueError(f"unknown workload {workload!r} (expected one of {WORKLOADS})")
        env = IntersectionVecEnv(config, num_envs=num_envs, backend=backend)
        runs.append({"env": env, "rng": np.random.default_rng(seed), "result": env.reset(seed=seed),
                     "workload": workload, "agent_steps": 0, "seconds": 0.0})

    def act(run):
        if run["workload"] == "random":
            return random_policy(run["env"], run["rng"])
        return route_follower(run["env"], run["result"])

    for run in runs:
        run["result"] = run["env"].step(act(run))
    steps = 0
    while steps < max_steps and sum(run["seconds"] for run in runs) < seconds * len(runs):
        for run in (runs if steps % 2 == 0 else runs[::-1]):
            run["agent_steps"] += int(run["env"].state.alive.sum())
            actions = act(run)
            start = time.perf_counter()
            run["result"] = run["env"].step(actions)
            run["seconds"] += time.perf_counter() - start
        steps += 1
        if on_step is not None:
            on_step()
    return [SimRun(backend, num_envs, steps, run["agent_steps"], run["seconds"])
            for (backend, num_envs, _, _), run in zip(entries, runs)]


def bench_sim(seconds: float = 5.0, reference_seconds: float = 10.0, env_counts: tuple[int, ...] = (1, 64),
              console: Console | None = None) -> dict:
    console = console or Console(stderr=True)
    config = ScenarioConfig()
    plan = [("optima", e, seconds, config, "random") for e in env_counts]
    plan.append(("highway", 1, reference_seconds, config, "random"))
    modes = ("rigid", "continue")
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as progress:
        def timed(label, entries, budget):
            task = progress.add_task(label, total=None)
            result = time_sims(entries, budget, on_step=lambda: progress.advance(task))
            progress.remove_task(task)
            return result

        runs = [timed(f"{backend} E={envs} {cfg.crash_mode} {workload}", [(backend, envs, cfg, workload)], budget)[0]
                for backend, envs, budget, cfg, workload in plan]
        # the two contact modes of each workload side by side, so that their ratio is one of the same spell
        contact_runs = {}
        for workload in WORKLOADS:
            pair = timed(f"optima E={max(env_counts)} rigid | continue {workload}",
                         [("optima", max(env_counts), config.replace(crash_mode=m), workload) for m in modes], seconds)
            contact_runs.update({(workload, m): run for m, run in zip(modes, pair)})
        humans = config.num_vehicles // 2  # the IDM drivers' cost: half the scene human, in the same spell
        mixed = timed(f"optima E={max(env_counts)} all CAVs | {humans} humans",
                      [("optima", max(env_counts), c, "random") for c in (config, config.replace(human_vehicles=humans))],
                      seconds)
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
        rate = {mode: contact_runs[workload, mode].agent_steps_per_s for mode in modes}
        by_workload[workload] = {"agent_steps_per_s": rate, "rigid_over_continue": rate["rigid"] / rate["continue"]}
        console.print(f"E={max(env_counts)} {workload}: rigid {rate['rigid']:,.0f} agent-steps/s, continue "
                      f"(pass through) {rate['continue']:,.0f} ({rate['rigid'] / rate['continue']:.2f}x)")
    cav_rate, mixed_rate = (r.agent_steps_per_s for r in mixed)
    console.print(f"E={max(env_counts)} random: all CAVs {cav_rate:,.0f} vehicle-steps/s, {humans} of them human "
                  f"{mixed_rate:,.0f} ({mixed_rate / cav_rate:.2f}x)")
    return {
        "agents": config.num_vehicles,
        "human_traffic": {"num_envs": max(env_counts), "human_vehicles": humans,
                          "vehicle_steps_per_s": {"all_cav": cav_rate, "mixed": mixed_rate},
                          "mixed_over_all_cav": mixed_rate / cav_rate},
        "crash_mode": config.crash_mode,
        "optima": {"agent_steps_per_s": best.agent_steps_per_s, "num_envs": best.num_envs, "threads": 1,
                   "by_num_envs": {str(r.num_envs): r.agent_steps_per_s for r in ours}},
        "highway_env": {"agent_steps_per_s": reference.agent_steps_per_s, "num_envs": 1, "road": "Road"},
        "speedup": best.agent_steps_per_s / reference.agent_steps_per_s,
        "crash_modes": {"num_envs": max(env_counts), "by_workload": by_workload},
    }
