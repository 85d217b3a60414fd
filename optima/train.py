"""`optima train`: the main job. Local processes, one progress bar, outputs in runs/<name>/, evaluation."""

from __future__ import annotations

import dataclasses
import time
from datetime import datetime
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from optima.config import OptimaConfig, parse_duration
from optima.evaluate import evaluate, policy_actions, summarize, write_reports
from optima.launcher import CurveLog, LocalDeployment, Monitor, free_port, plot_curves
from optima.algos import load_policy
from optima.rl.checkpoint import latest_checkpoint
from optima.sim.core import IntersectionVecEnv
from optima.sim.render import record_episode


def prepare(config: OptimaConfig, resume: bool) -> tuple[OptimaConfig, Path]:
    """A fresh run folder (a timestamp suffix when the name is taken), a free local router port."""
    run = config.run
    name = run.name
    if not resume and (Path(run.runs_dir) / name).exists():
        name = f"{name}-{datetime.now():%Y%m%d-%H%M%S}"
    transport = config.transport
    if transport.router.startswith("tcp/127.0.0.1:"):
        transport = dataclasses.replace(transport, router=f"tcp/127.0.0.1:{free_port()}")
    learner = dataclasses.replace(config.learner, dist_port=free_port())
    config = dataclasses.replace(config, run=dataclasses.replace(run, name=name), transport=transport,
                                 learner=learner)
    return config, Path(run.runs_dir) / name


def train(config: OptimaConfig, resume: bool = False, console: Console | None = None) -> Path:
    console = console or Console()
    config, run_dir = prepare(config, resume)
    budget = parse_duration(config.run.budget)
    deployment = LocalDeployment(config, run_dir)  # writes run_dir/config.yaml before anything is printed
    console.print(f"[bold]OPTIMA[/bold] run [cyan]{config.run.name}[/cyan] ({config.algo.name}-{config.algo.policy})"
                  f" -> {run_dir}  budget {config.run.budget}")
    monitor = Monitor(config)
    curves = CurveLog(run_dir / "curves.csv")
    start = time.monotonic()
    interrupted = False
    try:
        deployment.start_all(resume=resume)
        columns = (TextColumn("[bold]train"), BarColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                   TextColumn("{task.fields[info]}"))
        with Progress(*columns, console=console) as progress:
            task = progress.add_task("train", total=budget, info="starting services")
            last_samples, last_time = 0.0, start
            while (elapsed := time.monotonic() - start) < budget:
                time.sleep(min(2.0, budget - elapsed))  # the progress bar's refresh tick
                s = monitor.summary()
                now = time.monotonic()
                rate = (s["samples"] - last_samples) / max(now - last_time, 1e-9)
                last_samples, last_time = s["samples"], now
                curves.append(now - start, s)
                progress.update(task, completed=now - start, info=(
                    f"samples {s['samples']:,.0f} ({rate:,.0f}/s)  updates {s['updates']:.0f}  "
                    f"gap {s['version_gap']:.1f}  discarded {100 * s['discarded']:.1f}%  "
                    f"success {100 * s['success_rate']:.1f}%"))
                failed = deployment.failed()
                if failed:
                    names = ", ".join(f"{p.service}-{p.index} (see {p.log_path})" for p in failed)
                    raise RuntimeError(f"service process exited: {names}")
    except KeyboardInterrupt:
        interrupted = True
        console.print("[yellow]interrupted: stopping services, writing the final checkpoint[/yellow]")
    finally:
        monitor.close()
        deployment.close()
    plot_curves(run_dir / "curves.csv", run_dir / "learning_curves.png")
    finish(config, run_dir, console, episodes=config.run.eval_episodes if not interrupted else
           min(config.run.eval_episodes, 10))
    return run_dir


def finish(config: OptimaConfig, run_dir: Path, console: Console, episodes: int) -> None:
    checkpoint = latest_checkpoint(run_dir / "checkpoints")
    if checkpoint is None:
        console.print("[red]no checkpoint was written; see the learner log[/red]")
        return
    model, meta, _ = load_policy(checkpoint)
    results = evaluate(model, config.scenario, episodes, num_envs=config.run.eval_envs, seed=config.run.seed + 1000)
    title = f"{config.run.name} @ version {meta['version']}, {episodes} evaluation episodes"
    write_reports(summarize(results), results, run_dir, title, console)
    env = IntersectionVecEnv(config.scenario, num_envs=1)
    record_episode(env, lambda e, r: policy_actions(model, r), steps=config.scenario.horizon,
                   seed=config.run.seed + 7, png=run_dir / "eval_step.png", gif=run_dir / "eval.gif",
                   frame_every=4)
    console.print(f"wrote {run_dir}/eval.json, eval.md, eval.gif, learning_curves.png, checkpoints/")
