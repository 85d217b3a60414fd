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


def time_sim(backend: str, num_envs: int, seconds: float, config: ScenarioConfig, seed: int = 0,
             max_steps: int = 100_000, on_step=None) -> SimRun:
    """Random actions for about `seconds` (after one warm-up step); counts agent-steps of acting agents."""
    env = IntersectionVecEnv(config, num_envs=num_envs, backend=backend)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    shape = (num_envs, config.num_vehicles, 2)
    env.step(rng.uniform(-1, 1, shape))
    agent_steps = steps = 0
    start = time.perf_counter()
    while steps < max_steps and time.perf_counter() - start < seconds:
        agent_steps += int(env.state.alive.sum())
        env.step(rng.uniform(-1, 1, shape))
        steps += 1
        if on_step is not None:
            on_step()
    return SimRun(backend, num_envs, steps, agent_steps, time.perf_counter() - start)


def bench_sim(seconds: float = 5.0, reference_seconds: float = 10.0, env_counts: tuple[int, ...] = (1, 64),
              console: Console | None = None) -> dict:
    console = console or Console(stderr=True)
    config = ScenarioConfig()
    runs: list[SimRun] = []
    plan = [("optima", e, seconds, config) for e in env_counts] + [("highway", 1, reference_seconds, config)]
    # rigid contacts against vehicles that pass through each other, in the same run
    other = config.replace(crash_mode="rigid" if config.crash_mode != "rigid" else "continue")
    plan.insert(len(env_counts), ("optima", max(env_counts), seconds, other))
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as progress:
        for backend, envs, budget, cfg in plan:
            task = progress.add_task(f"{backend} E={envs} {cfg.crash_mode}", total=None)
            run = time_sim(backend, envs, budget, cfg, on_step=lambda: progress.advance(task))
            runs.append(run)
            progress.remove_task(task)
    modes = {cfg.crash_mode: run for (_, _, _, cfg), run in zip(plan, runs) if run.backend == "optima"
             and run.num_envs == max(env_counts)}
    runs = [run for (_, _, _, cfg), run in zip(plan, runs) if cfg is config]
    ours = [r for r in runs if r.backend == "optima"]
    best = max(ours, key=lambda r: r.agent_steps_per_s)
    reference = runs[-1]
    table = Table(title=f"intersection-40 simulator, {config.num_vehicles} vehicles, random actions, 1 thread")
    for col in ("backend", "envs", "steps", "agent-steps/s", "speedup"):
        table.add_column(col, justify="right")
    for r in runs:
        table.add_row(r.backend, str(r.num_envs), str(r.steps), f"{r.agent_steps_per_s:,.0f}",
                      f"{r.agent_steps_per_s / reference.agent_steps_per_s:,.0f}x")
    console.print(table)
    console.print(f"E={max(env_counts)}: rigid contacts {modes['rigid'].agent_steps_per_s:,.0f} agent-steps/s, "
                  f"continue (pass through) {modes['continue'].agent_steps_per_s:,.0f}")
    return {
        "agents": config.num_vehicles,
        "optima": {"agent_steps_per_s": best.agent_steps_per_s, "num_envs": best.num_envs, "threads": 1,
                   "by_num_envs": {str(r.num_envs): r.agent_steps_per_s for r in ours}},
        "highway_env": {"agent_steps_per_s": reference.agent_steps_per_s, "num_envs": 1, "road": "Road"},
        "speedup": best.agent_steps_per_s / reference.agent_steps_per_s,
        "crash_modes": {"num_envs": max(env_counts), "crash_mode": config.crash_mode,
                        "agent_steps_per_s": {m: r.agent_steps_per_s for m, r in modes.items()},
                        "rigid_over_continue": modes["rigid"].agent_steps_per_s / modes["continue"].agent_steps_per_s},
    }
