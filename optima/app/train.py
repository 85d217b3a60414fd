"""`optima train`: the main job. Local processes, one progress bar, outputs in runs/<name>/, evaluation."""

from __future__ import annotations

import dataclasses
import json
import time
from collections import deque
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.text import Text

from optima.budget import parse_budget
from optima.config import ALGORITHM_NAMES, ConfigError, OptimaConfig, load_config
from optima.app.evaluate import evaluate, mixed_actions, policy_actions, summarize, write_reports
from optima.app.launcher import LocalDeployment, ServiceFailed, free_port
from optima.app.monitor import Monitor
from optima.app.selection import EVAL_SEED, candidates, choose, cost_limit
from optima.app.curves import CurveLog, plot_curves
from optima.process import Interrupts
from optima.wire.keys import instance_index
from optima.wire.telemetry import RUN_VIEW
from optima.policies import with_partners
from optima.rl.checkpoint import latest_checkpoint, read_meta
from optima.sim.core import IntersectionVecEnv
from optima.sim.render import record_episode


def prepare(config: OptimaConfig, resume: bool) -> tuple[OptimaConfig, Path]:
    """A fresh run folder (a timestamp suffix when the name is taken); free ports where the config asks for them
    (router and rendezvous port 0, a taken metrics range); a configured port is used as given."""
    run = config.run
    name = run.name
    if resume:
        config = resumed_config(config)
    with_partners(None, config)  # partner checkpoints that cannot drive this scene: refused before anything starts
    if not resume and (Path(run.runs_dir) / name).exists():
        name = f"{name}-{datetime.now():%Y%m%d-%H%M%S}"
    transport = config.transport
    host, _, port = transport.router.rpartition(":")
    if port == "0":
        transport = dataclasses.replace(transport, router=f"{host}:{free_port()}")
    learner = config.learner if config.learner.dist_port else dataclasses.replace(config.learner,
                                                                                 dist_port=free_port())
    config = dataclasses.replace(config, run=dataclasses.replace(run, name=name), transport=transport,
                                 learner=learner)
    return config, Path(run.runs_dir) / name


STARTUP_WAIT_S = 120.0
"""How long the budget's clock waits for the first learner report (a service that exits ends the wait)."""
RATE_WINDOW_S = 10.0
"""The display's samples/s is over this many seconds: updates are discrete, and one tick may hold none."""

RUN_DEFINING = ("scenario", "algo", *ALGORITHM_NAMES)
"""Sections a resumed run takes from its own saved config: they define the model and the problem it learns."""


def resumed_config(config: OptimaConfig) -> OptimaConfig:
    """The run's saved config for RUN_DEFINING sections, the command line's for the rest (budget, ports...)."""
    saved_path = Path(config.run.runs_dir) / config.run.name / "config.yaml"
    if not saved_path.exists():
        raise ConfigError(f"--resume: no run {config.run.name!r} in {config.run.runs_dir} ({saved_path} is missing)")
    saved = load_config(str(saved_path))
    ignored = [s for s in RUN_DEFINING if getattr(saved, s) != getattr(config, s)]
    if ignored:
        Console(stderr=True).print(f"[yellow]--resume keeps the run's own {', '.join(ignored)} settings "
                                   f"({saved_path}); the command line's differ and are ignored[/yellow]")
    return dataclasses.replace(config, **{s: getattr(saved, s) for s in RUN_DEFINING})


def spent_seconds(run_dir: Path) -> float:
    """The training seconds the run's newest checkpoint had spent: a resumed run's budget counts them, as its
    learner's schedules do (0 for a checkpoint from before they were recorded)."""
    found = latest_checkpoint(run_dir / "checkpoints")
    return float(read_meta(found).get("seconds", 0.0)) if found is not None else 0.0


def train(config: OptimaConfig, resume: bool = False, console: Console | None = None) -> Path:
    console = console or Console()
    config, run_dir = prepare(config, resume)
    budget = parse_budget(config.run.budget)
    deployment = LocalDeployment(config, run_dir)  # writes run_dir/config.yaml before anything is printed
    config = deployment.config  # with the run's generated credentials
    console.print(f"[bold]OPTIMA[/bold] run [cyan]{config.run.name}[/cyan] ({config.algo.name}-{config.algo.policy})"
                  f" -> {run_dir}")
    console.print(f"  {budget.describe()} of training, then a {config.run.eval_episodes}-episode evaluation")
    monitor = Monitor(config)
    from torch.utils.tensorboard import SummaryWriter  # tensorboard's import is slow: not for `optima --help`

    board = SummaryWriter(str(run_dir / "tensorboard"), filename_suffix=".launcher")
    start = time.monotonic()
    interrupted, failure = False, ""
    # Ctrl-C and SIGTERM (docker, systemd, timeout) alike: a clean stop, the final checkpoint, an evaluation;
    # one more while stopping must not cut the shutdown short
    notice = lambda count: count > 1 and console.print("[yellow]stopping, please wait[/yellow]")
    with Interrupts(deployment.exited, on_signal=notice) as interrupts:
        asked = lambda m: interrupts.requested.is_set()
        try:
            deployment.start_all(resume=resume)
            # the budget is training time: its clock starts once a learner reports, not while processes import
            monitor.wait_for(lambda m: bool(m.of("learner")) or deployment.exited.is_set(), STARTUP_WAIT_S)
            interrupts.check()
            start = time.monotonic() - (spent_seconds(run_dir) if resume else 0.0)
            if config.metrics.port and monitor.wait_for(lambda m: metrics_ports(m, deployment) or asked(m), 120):
                interrupts.check()
                console.print(f"  metrics (/metrics, /livez, /readyz) on {config.metrics.bind}: "
                              f"{metrics_ports(monitor, deployment)}")
            watch(console, config, budget, deployment, monitor, CurveLog(run_dir / "curves.csv", keep=resume), board,
                  start, interrupts)
        except KeyboardInterrupt:
            interrupted = True
            console.print("[yellow]interrupted: stopping services, writing the final checkpoint[/yellow]")
        except ServiceFailed as exc:
            failure = str(exc)
            console.print(f"[red]error: {failure}[/red]")
        finally:
            s = shut_down(deployment, monitor, board)
    elapsed = time.monotonic() - start
    console.print(f"trained {elapsed / 60:.1f} min: {s['samples']:,.0f} samples "
                  f"({s['samples'] / max(elapsed, 1e-9):,.0f}/s), {s['updates']:.0f} updates, "
                  f"success {100 * s['success_rate']:.0f}% and {s['crash_vehicle']:.1f} crash vehicle-steps "
                  f"per episode (last {len(monitor.episodes)} episodes)")
    plot_curves(run_dir / "curves.csv", run_dir / "learning_curves.png",
                f"{config.run.name}: {config.algo.name}-{config.algo.policy}, {config.scenario.num_vehicles} vehicles")
    run_summary = {"seconds": round(elapsed, 1), **{t.key: s[t.key] for t in RUN_VIEW},
                   "policy_version": s["version"], "interrupted": interrupted, "failure": failure,
                   "restarts": dict(deployment.restarts), "monitor_rejected_messages": s["monitor_rejected"],
                   "units": {"seconds": "s", **{t.key: t.unit for t in RUN_VIEW}}}
    (run_dir / "run.json").write_text(json.dumps(run_summary, indent=2))
    if config.run.evaluate:
        # interrupted or failed: the newest checkpoint, without a choice
        finish(config, run_dir, console, run_summary, episodes=config.run.eval_episodes if not interrupted else
               min(config.run.eval_episodes, 10),
               choose_among=1 if interrupted or failure else config.run.select_checkpoints)
    if failure:
        raise ServiceFailed(failure)
    return run_dir


def watch(console: Console, config: OptimaConfig, budget, deployment: LocalDeployment, monitor: Monitor,
          curves: CurveLog, board, start: float, interrupts: Interrupts) -> None:
    """Until the budget is spent: supervise the services (restarts), and on every tick of the display append
    to curves.csv, TensorBoard and the three lines of progress (raises ServiceFailed, and KeyboardInterrupt once
    `interrupts` noted a signal)."""
    progress = budget_progress(console, budget)
    task = progress.add_task("train", total=budget.samples if budget.in_samples else budget.seconds,
                             budget=config.run.budget)
    stats, faults = Text("starting services"), Text("")
    say = lambda line: console.print(f"[yellow]{line}[/yellow]")
    s = monitor.summary()
    with live_display(console, Group(progress, stats, faults)):
        recent = deque([(start, s["samples"])])  # (time, samples) within RATE_WINDOW_S
        while (elapsed := time.monotonic() - start) < budget.seconds and s["samples"] < budget.samples:
            # the display's refresh tick, cut short when a service exits or a restart is due
            due = deployment.next_restart_in()
            deployment.exited.wait(min(2.0, budget.seconds - elapsed, due if due is not None else 2.0))
            interrupts.check()  # before supervising: services that took the terminal's Ctrl-C are not restarted
            deployment.supervise(say)
            s = monitor.summary()
            now = time.monotonic()
            while len(recent) > 1 and now - recent[1][0] >= RATE_WINDOW_S:
                recent.popleft()
            rate = (s["samples"] - recent[0][1]) / max(now - recent[0][0], 1e-9)
            recent.append((now, s["samples"]))
            curves.append(now - start, s)
            log_progress(board, s, rate, config)
            progress.update(task, completed=s["samples"] if budget.in_samples else now - start)
            stats.plain = stats_line(s, rate, config)
            faults.plain = fault_line(deployment.restarts, s)


def shut_down(deployment: LocalDeployment, monitor: Monitor, board) -> dict:
    """Stop every service (final checkpoint) and return the summary with their final reports."""
    board.close()
    deployment.stop_all()
    s = monitor.summary()
    monitor.close()
    deployment.close()
    return s


def budget_progress(console: Console, budget) -> Progress:
    """The display's first line: time spent, and what is left of a time budget or how many samples of a sample
    budget are consumed."""
    left = ((TextColumn("{task.completed:,.0f} of {task.total:,.0f} samples"),) if budget.in_samples else
            (TextColumn("of {task.fields[budget]}, left"), TimeRemainingColumn(compact=True)))
    return Progress(TextColumn("[bold]train"), BarColumn(bar_width=None), TimeElapsedColumn(), *left,
                    console=console, expand=True)


@contextmanager
def live_display(console: Console, renderable):
    """rich's Live, whose last line is closed when the output is piped (rich leaves it open)."""
    try:
        with Live(renderable, console=console, refresh_per_second=4):
            yield
    finally:
        if not console.is_terminal:
            console.line()


def fault_line(restarts: dict[str, int], s: dict) -> str:
    """The third display line once a service was restarted: how many restarts, and what the faults cost
    (eval.json's run summary names each instance)."""
    if not restarts:
        return ""
    return (f"restarts {sum(restarts.values())} ({len(restarts)} services)  lost {s['updates_lost']:.0f} "
            f"updates, {s['sequences_lost']:.0f} sequences")


def metrics_ports(monitor: Monitor, deployment: LocalDeployment) -> str:
    """'inference-0 :41231, buffer-0 :41232, ...' once every service reported its port, else ''."""
    ports = {f"{service}-{instance_index(service, s.header.instance)}": int(s.counters["metrics_port"])
             for service in deployment.counts() for s in monitor.of(service) if "metrics_port" in s.counters}
    if len(ports) < sum(deployment.counts().values()):
        return ""
    return ", ".join(f"{name} :{port}" for name, port in sorted(ports.items()))


def constrained(config: OptimaConfig) -> bool:
    return cost_limit(config) is not None


def late_constrained(config: OptimaConfig) -> bool:
    """Whether the lateness constraint is on (ppo.travel_limit)."""
    return getattr(config.algorithm, "travel_limit", 0.0) > 0


def log_progress(board, s: dict, rate: float, config: OptimaConfig) -> None:
    """Episode metrics and throughput in TensorBoard against samples consumed, so it alone shows learning;
    with a constraint, its episode cost against the limit and the multiplier."""
    step = int(s["samples"])
    tags = [("success_rate", "episode/success_rate"), ("crash_vehicle", "episode/crash_vehicle"),
            ("episode_return", "episode/return"), ("discarded", "buffer/discarded_fraction"),
            ("version_gap", "buffer/version_gap")]
    if constrained(config):
        tags += [("episode_cost", "constraint/episode_cost"), ("episode_success", "constraint/episode_success"),
                 ("cost_limit", "constraint/cost_limit"), ("cost_multiplier", "constraint/multiplier"),
                 ("constraint_start", "constraint/start"), ("episode_travel", "constraint/episode_travel")]
    if late_constrained(config):
        tags += [("travel_limit", "constraint/travel_limit"), ("travel_multiplier", "constraint/travel_multiplier")]
    for key, tag in tags:
        if s[key] == s[key]:  # NaN until the first episode ends
            board.add_scalar(tag, s[key], step)
    board.add_scalar("throughput/samples_per_s", rate, step)


def stats_line(s: dict, rate: float, config: OptimaConfig) -> str:
    """The training display's second line (and with a constraint a third: cost against limit, multiplier);
    each fits 80 columns."""
    success = "-" if s["success_rate"] != s["success_rate"] else f"{100 * s['success_rate']:.0f}%"
    crash = "-" if s["crash_vehicle"] != s["crash_vehicle"] else f"{s['crash_vehicle']:.1f}"
    line = (f"{rate:,.0f} samples/s  {s['updates']:.0f} upd  success {success}  crash/ep {crash}  "
            f"gap {s['version_gap']:.1f}  disc {100 * s['discarded']:.0f}%")
    if constrained(config):
        cost = "-" if s["episode_cost"] != s["episode_cost"] else f"{s['episode_cost']:.1f}"
        limit = config.algorithm.cost_limit if s["cost_limit"] != s["cost_limit"] else s["cost_limit"]
        waiting = s["constraint_start"] != s["constraint_start"]
        line += (f"\n{config.algorithm.constraint} constraint: episode cost {cost}, limit {limit:.1f}, "
                 + ("waiting" if waiting else f"multiplier {s['cost_multiplier']:.3f}"))
        if late_constrained(config):
            travel = "-" if s["episode_travel"] != s["episode_travel"] else f"{s['episode_travel']:.0f}"
            line += (f"\ntravel steps per vehicle {travel}, limit {config.algorithm.travel_limit:.0f}, "
                     + ("waiting" if waiting else f"multiplier {s['travel_multiplier']:.3f}"))
    return line


def finish(config: OptimaConfig, run_dir: Path, console: Console, run_summary: dict, episodes: int,
           choose_among: int) -> None:
    """The evaluation of the best of `choose_among` late checkpoints (optima/app/selection.py): eval.json,
    eval.md, the recorded episode."""
    picks = candidates(run_dir / "checkpoints", choose_among, config.run.select_window)
    if not picks:
        console.print("[red]no checkpoint was written; see the learner log[/red]")
        return
    if len(picks) > 1:
        console.print(f"choosing the best of {len(picks)} checkpoints on {config.run.select_episodes} episodes each")
    chosen, (policies, groups), rows = choose(config, picks, config.run.select_episodes)
    model = policies[0] if groups else policies
    results = evaluate(policies, config.scenario, episodes, num_envs=config.run.eval_envs,
                       seed=config.run.seed + EVAL_SEED, groups=groups)
    title = f"{config.run.name} @ version {rows[chosen]['version']}, {episodes} evaluation episodes"
    write_reports(summarize(results), results, run_dir, title, console,
                  run={**run_summary, "checkpoint": picks[chosen].name, "selection": rows})
    env = IntersectionVecEnv(config.scenario, num_envs=1)
    env.policy_groups = groups
    drive = (lambda e, r: mixed_actions(policies, e, r, True)) if groups else (lambda e, r: policy_actions(model, r))
    record_episode(env, drive, steps=config.scenario.horizon,
                   seed=config.run.seed + 7, png=run_dir / "eval_step.png", gif=run_dir / "eval.gif",
                   frame_every=4)
    console.print(f"wrote {run_dir}/eval.json, eval.md, eval.gif, learning_curves.png, checkpoints/")
